"""The paper's indices over a steady-state window, e = y - yd [m]:

    Mz = max |e|,  Az = (1/T) int |e| dt,  Sz = sqrt((1/T) int (|e| - Az)^2 dt)

Integrals are sample means over uniformly spaced samples in [t0, t1] (the control-period samples).
"""

from __future__ import annotations

import numpy as np


def tracking_indices(t: np.ndarray, e: np.ndarray, window: tuple[float, float]) -> dict[str, float]:
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    if t.shape != e.shape or t.ndim != 1:
        raise ValueError(f"t and e must be 1-D of one length, got {t.shape} and {e.shape}")
    t0, t1 = window
    sel = (t >= t0 - 1e-12) & (t <= t1 + 1e-12)
    if not np.any(sel):
        raise ValueError(f"window {window} contains no sample (t in [{t.min()}, {t.max()}])")
    a = np.abs(e[sel])
    az = float(a.mean())
    return {"Mz": float(a.max()), "Az": az, "Sz": float(np.sqrt(np.mean((a - az) ** 2))),
            "RMSE": float(np.sqrt(np.mean(e[sel] ** 2)))}
