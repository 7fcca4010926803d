"""rgb_array rendering of an episode so far: y, yd and the bounds on top, the voltage below."""

from __future__ import annotations

import numpy as np


def render_history(hist: np.ndarray, title: str) -> np.ndarray:
    """hist rows: (t, y, yd, F1, F2, u). Returns an (H, W, 3) uint8 image."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 4), dpi=80)
    canvas = FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    if len(hist):
        t = hist[:, 0]
        ax1.plot(t, hist[:, 1], label="y")
        ax1.plot(t, hist[:, 2], "--", label="yd")
        ax1.plot(t, -hist[:, 3], "k:", label="-F1, F2")
        ax1.plot(t, hist[:, 4], "k:")
        ax2.plot(t, hist[:, 5], color="tab:red")
    ax1.set_ylabel("position (m)")
    ax1.legend(loc="upper right", fontsize=7)
    ax1.set_title(title)
    ax2.set_ylabel("u (V)")
    ax2.set_xlabel("t (s)")
    fig.tight_layout()
    canvas.draw()
    img = np.asarray(canvas.buffer_rgba())[..., :3].copy()
    return img
