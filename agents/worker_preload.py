"""Imported once by the process pool's fork server (agents.job_backend), so that each worker it
forks starts with the heavy modules loaded instead of importing them again (about 3.5 CPU-s per
worker: torch, Stable-Baselines3, numba and the kernels' modules).

The thread limits are set first, before numpy's BLAS and torch read them, as each worker had them.
JAX is not imported here: it starts threads, and a fork of a threaded process can deadlock.
"""

import os

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import agents  # noqa: E402, F401  (hydro_env and the env registry)

try:
    import stable_baselines3  # noqa: F401
    import torch  # noqa: F401
except ImportError:  # a scripted-only install
    pass
