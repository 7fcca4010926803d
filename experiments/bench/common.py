"""What every bench module shares: the budget, the targets, timing helpers and the machine record."""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent.parent
TARGETS = {"step_vs_pendulum": ("<=", 1.5), "substeps_per_s": (">=", 2e6),
           "reproduce_paper_s": ("<=", 20.0), "vs_solve_ivp": (">=", 100.0),
           "sac_env_fraction": ("<=", 0.1), "ray_speedup_2_workers": (">=", 1.7),
           "ray_overhead_s": ("<=", 15.0), "suite_scripted_s": ("<=", 30.0),
           "sac_sbx_speedup": (">=", 2.5)}
NOISE_OFF = {"sigma_y": 0.0, "sigma_v": 0.0, "sigma_p1": 0.0, "sigma_p2": 0.0}


@dataclass(frozen=True)
class Budget:
    """How much each figure measures. ``FULL`` gives the published figures; ``TINY`` runs every
    figure in a few seconds (a smoke run: its numbers are noise)."""

    step_repeats: int = 7           # interleaved repeats of the per-step timings
    step_n: int = 2000              # steps per timing (HydroServo-v0, Pendulum-v1, residual at 1 ms)
    step_n_10ms: int = 400          # steps per timing of the residual env at its 10 ms agent period
    substeps_plants: int = 64       # plants of the batch loop
    substeps_steps: int = 1000      # control periods of the batch loop
    substeps_repeats: int = 5
    vector_steps: int = 500         # steps per timing of the vector env
    period_repeats: int = 15
    period_duration_s: float = 2.0  # closed loop of the period breakdown
    ivp_duration_s: float = 2.0     # closed loop of the solve_ivp comparison
    ivp_repeats: int = 7
    ivp_inner: int = 5              # back-to-back runs of ours per repeat (each ~2 ms)
    sac_timesteps: int = 2000
    sac_learning_starts: int = 200
    import_cold_cache: bool = True  # also time the first use with an empty numba cache (minutes)
    reproduce_runs: int = 2
    reproduce_figures: bool = True  # reproduce_paper with its PNG figures
    ray_jobs: int = 4               # training runs of the Ray throughput figure (0: not measured)
    ray_job_timesteps: int = 3000   # agent steps per run (1000 warm-up, 2000 with gradient steps)
    ray_overhead: bool = True       # time the quick benchmark on both backends (about 2 x 40 s)
    suite_conditions: int | None = None  # conditions of envelope-v0 timed (None: all 64)
    sbx_timesteps: int = 1000       # timed training steps per backend and repeat (0: not measured)
    sbx_repeats: int = 9            # paired repeats (sbx and sb3 back to back); the median ratio
    sbx_warm_steps: int = 200       # training steps after the first update, before the timing
    sbx_multi_step: bool = True     # also time train_freq = gradient_steps = 10


FULL = Budget()
TINY = Budget(step_repeats=1, step_n=50, step_n_10ms=10, substeps_plants=4, substeps_steps=50,
              substeps_repeats=1, vector_steps=20, period_repeats=1, period_duration_s=0.1,
              ivp_duration_s=0.05, ivp_repeats=1, ivp_inner=1, sac_timesteps=250,
              sac_learning_starts=200, import_cold_cache=False, reproduce_runs=1,
              reproduce_figures=False, ray_jobs=0, ray_overhead=False, suite_conditions=2,
              sbx_timesteps=0)


def median(xs: list[float]) -> float:
    return float(statistics.median(xs))


def timed(f: Callable[[], Any]) -> float:
    """Wall time of one call of f [s]."""
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def machine() -> dict[str, Any]:
    """The machine and the versions the figures were measured with."""
    import gymnasium as gym
    import numba
    import numpy as np
    import scipy
    import stable_baselines3
    import torch

    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    return {"platform": platform.platform(), "machine": platform.machine(), "cpu": cpu,
            "cpu_count": os.cpu_count(), "cpus_usable": usable,
            "python": platform.python_version(), "numba": numba.__version__,
            "numpy": np.__version__, "scipy": scipy.__version__, "gymnasium": gym.__version__,
            "stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__,
            "load_average": load_average()}


def load_average() -> list[float] | None:
    return list(os.getloadavg()) if hasattr(os, "getloadavg") else None
