"""A training run's learning curve from its ``monitor.csv`` (SB3's Monitor format): cumulative agent
steps against the mean reward per agent step of each episode."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def learning_curves(run_dirs: list[Path]) -> list[tuple[np.ndarray, np.ndarray]]:
    """One (steps, reward per step) pair per run folder that has logged an episode."""
    curves = []
    for d in run_dirs:
        f = d / "monitor.csv"
        if not f.exists():
            continue
        rows = [ln.split(",") for ln in f.read_text().splitlines()[2:] if ln.strip()]
        if not rows:
            continue
        r = np.array([float(x[0]) for x in rows])
        n = np.array([float(x[1]) for x in rows])
        curves.append((np.cumsum(n), r / n))  # mean reward per agent step
    return curves
