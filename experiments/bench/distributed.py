"""``ray_speedup_2_workers`` and ``ray_overhead_s``: what the Ray backend buys and costs on this machine.

- ``ray_speedup_2_workers``: wall time of ``ray_jobs`` short training runs (SAC-residual-ref on
  example3, ``ray_job_timesteps`` agent steps each, one torch thread) on a local Ray instance with one
  CPU over the same jobs with two CPUs. Each instance is started and warmed (one job) before the
  timing, so the figure is the throughput of training runs, not Ray's start-up.
- ``ray_overhead_s``: wall time of ``python -m experiments.benchmark --quick`` with ``--backend ray``
  minus the same with ``--backend process`` (two workers each, fresh processes, Ray's start-up and
  shutdown included).

Both are None, with a note, when Ray is not installed (``pip install -e ".[distributed]"``) or the
budget has ``ray_jobs = 0`` (the tiny one).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from experiments.bench.common import FULL, REPO, Budget


def train_job(job: dict[str, Any]) -> dict[str, Any]:
    """One short training run into a fresh directory; its wall time."""
    from agents.training import train

    t0 = time.perf_counter()
    train("sac-residual-ref", "example3", job["timesteps"], job["seed"], job["dir"], checkpoint_every=0,
          progress_bar=False)
    return {"train_s": time.perf_counter() - t0}


def _ray_throughput(cpus: int, n_jobs: int, timesteps: int, root: Path) -> float:
    import ray

    from agents.job_backend import Backend, run_jobs

    ray.init(num_cpus=cpus, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        backend = Backend("ray", cpus)
        warm = [{"timesteps": 10, "seed": 0, "dir": str(root / f"warm{cpus}-{i}")} for i in range(cpus)]
        run_jobs(train_job, warm, backend, warm=None)  # start and warm the workers
        jobs = [{"timesteps": timesteps, "seed": i, "dir": str(root / f"c{cpus}-j{i}")}
                for i in range(n_jobs)]
        t0 = time.perf_counter()
        run_jobs(train_job, jobs, backend, warm=None)
        return time.perf_counter() - t0
    finally:
        ray.shutdown()


def _quick_benchmark_s(backend: str, out: Path) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "experiments.benchmark", "--quick", "--out", str(out),
                    "--backend", backend, "--workers", "2"], cwd=REPO, check=True,
                   stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def bench_distributed(budget: Budget = FULL) -> dict[str, Any]:
    try:
        import ray  # noqa: F401
    except ImportError:
        note = "Ray is not installed (pip install -e \".[distributed]\")"
        return {"ray_speedup_2_workers": None, "ray_overhead_s": None, "ray_note": note}
    if budget.ray_jobs == 0:  # the tiny budget: starting Ray twice would be most of a smoke run
        return {"ray_speedup_2_workers": None, "ray_overhead_s": None,
                "ray_note": "not measured on this budget"}
    from agents.job_backend import warm_numba_cache

    warm_numba_cache()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        t1 = _ray_throughput(1, budget.ray_jobs, budget.ray_job_timesteps, root)
        t2 = _ray_throughput(2, budget.ray_jobs, budget.ray_job_timesteps, root)
        out: dict[str, Any] = {
            "ray_speedup_2_workers": t1 / t2,
            "ray_throughput": {"jobs": budget.ray_jobs, "timesteps_per_job": budget.ray_job_timesteps,
                               "wall_1_worker_s": t1, "wall_2_workers_s": t2}}
        if budget.ray_overhead:
            tp = _quick_benchmark_s("process", root / "bq-process")
            tr = _quick_benchmark_s("ray", root / "bq-ray")
            out["ray_overhead_s"] = tr - tp
            out["ray_overhead"] = {"quick_benchmark_process_s": tp, "quick_benchmark_ray_s": tr}
        else:
            out["ray_overhead_s"] = None
            out["ray_overhead_note"] = "not measured on this budget"
    return out
