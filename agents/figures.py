"""The figure helpers of the experiments: draw, label, save atomically as PNG, close."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from hydro_env.atomic import atomic_write


def save_figure(path: Path, title: str, xlabel: str, ylabel: str, draw: Callable[[Any], None],
                logy: bool = False, legend: bool = True) -> str:
    """Create a 7 x 3.6 in figure (8.4 in wide with the legend, which sits right of the axes), ``draw(ax)``,
    label it and write it to ``path``; returns the name."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.4 if legend else 7, 3.6))
    draw(ax)
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if logy:
        ax.set_yscale("log")
    ax.grid(alpha=0.3)
    if legend:
        # outside the axes, so it hides no curve; loc="best" searched every drawn point for a
        # place (a third of the paper reproduction's figure time)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    return write_figure(fig, path)


def write_figure(fig: Any, path: Path, dpi: int = 90) -> str:
    """Write a drawn matplotlib figure to ``path`` as PNG, atomically (complete or absent), and close
    it; returns the file's name."""
    import matplotlib.pyplot as plt

    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"))
    plt.close(fig)
    return path.name
