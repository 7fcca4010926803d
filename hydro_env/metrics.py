"""The paper's indices over a steady-state window, e = y - yd [m]:

    Mz = max |e|,  Az = (1/T) int |e| dt,  Sz = sqrt((1/T) int (|e| - Az)^2 dt)

Integrals are sample means over uniformly spaced samples in [t0, t1] (the control-period samples).
Beside them the control effort of the applied voltage u [V]. Every metric key is defined here.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hydro_env.scenario import Scenario

MZ, AZ, SZ, RMSE = "Mz", "Az", "Sz", "RMSE"
TRACKING_KEYS = (MZ, AZ, SZ, RMSE)
MEAN_ABS_U, TV_U, SATURATION_FRACTION = "mean_abs_u", "tv_u", "saturation_fraction"
EFFORT_KEYS = (MEAN_ABS_U, TV_U, SATURATION_FRACTION)
INDEX_KEYS = TRACKING_KEYS + EFFORT_KEYS
VIOLATED = "violated"  # whether the episode left its bounds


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
    return {MZ: float(a.max()), AZ: az, SZ: float(np.sqrt(np.mean((a - az) ** 2))),
            RMSE: float(np.sqrt(np.mean(e[sel] ** 2)))}


def control_effort(u: np.ndarray, u_max: float) -> dict[str, float]:
    """Mean |u| [V], total variation of u [V] and the fraction of samples at the saturation +-u_max."""
    u = np.asarray(u, dtype=float)
    return {MEAN_ABS_U: float(np.mean(np.abs(u))), TV_U: float(np.sum(np.abs(np.diff(u)))),
            SATURATION_FRACTION: float(np.mean(np.abs(u) >= u_max * (1 - 1e-9)))}


def episode_metrics(t: np.ndarray, e: np.ndarray, u: np.ndarray, sc: Scenario,
                    violated: bool) -> dict[str, Any]:
    """The indices of one episode over the scenario's steady window: Mz, Az, Sz, RMSE, the control
    effort and saturation (of ``u`` in V) and whether the bounds were left; ``t`` in s, ``e`` in m."""
    t0, t1 = sc.steady_window
    sel = (t >= t0 - 1e-12) & (t <= t1 + 1e-12)
    if not np.any(sel):  # the episode ended before the window: judge what there is
        sel = np.ones_like(t, dtype=bool)
        t0, t1 = float(t[0]), float(t[-1])
    ind = tracking_indices(t[sel], e[sel], (t0, t1))
    ind.update(control_effort(u[sel], sc.u_max))
    ind[VIOLATED] = bool(violated)
    return ind
