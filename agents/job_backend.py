"""Where the experiments' independent jobs run: a local process pool (the default) or a Ray cluster.

A *job* is a JSON-able dict and its *function* a module-level callable ``fn(job) -> dict`` (JSON-able).
Both backends call the same function on the same job in a fresh worker with one torch thread, so a
run's figures do not depend on the backend or on the number of workers.

- **Resumption.** With ``result_path(job)`` given, each finished job's result is written atomically to
  that file, and a restarted run loads it instead of running the job again (on either backend).
- **Stopping.** A driver stopped by SIGTERM (``kill PID``, a scheduler's preemption) or SIGINT
  ends its pool's workers before it exits, so no orphaned job goes on training into a folder whose
  driver is gone; ``--resume`` continues from their last checkpoints.
- **Retries.** A job whose worker process dies (SIGKILL, out of memory, a lost node) is run again,
  up to ``max_retries`` times, and reported once. A job that *raises* is not retried: that is a bug,
  not a fault, and the error propagates.
- **Workers.** ``hydro_env`` is imported inside each task (Gymnasium's registry does not travel to a
  Ray worker), torch gets one thread (two runs side by side on two cores would otherwise oversubscribe),
  and the numba cache is warmed once in the driver before dispatch, so the workers load compiled
  kernels instead of compiling them each. numba writes its cache files to a temporary name and renames
  them, so concurrent writers on one machine (a cluster node's first job) leave a valid cache.

Ray is an optional dependency (``pip install -e ".[distributed]"``); it is imported only for
``--backend ray``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import signal
import socket
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

BACKENDS = ("process", "ray")
RAY_CONNECT_TIMEOUT_S = 5.0   # an unreachable --address is refused after this, not after Ray's minute

Job = dict[str, Any]
Result = dict[str, Any]


@dataclass(frozen=True)
class Backend:
    """Where jobs run. ``workers``: processes of the pool, or CPUs of a local Ray instance (ignored
    when joining a cluster with ``address``, whose CPUs are the cluster's). ``address``: ``"auto"``
    (the cluster this machine belongs to) or ``"HOST:PORT"`` of a running Ray head; Ray only."""

    name: str = "process"
    workers: int = 2
    address: str | None = None
    max_retries: int = 2

    def __post_init__(self) -> None:
        if self.name not in BACKENDS:
            raise ValueError(f"name = {self.name!r}: the backend is one of {list(BACKENDS)}")
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1:
            raise ValueError(f"workers = {self.workers!r} must be an integer in [1, inf)")
        if isinstance(self.max_retries, bool) or not isinstance(self.max_retries, int) \
                or self.max_retries < 0:
            raise ValueError(f"max_retries = {self.max_retries!r} must be an integer in [0, inf)")
        if self.address is not None:
            if self.name != "ray":
                raise ValueError(f"address = {self.address!r} needs backend 'ray', not {self.name!r}")
            parse_address(self.address)


def parse_address(address: str) -> tuple[str, int] | None:
    """``"auto"`` -> None; ``"HOST:PORT"`` -> (host, port); anything else raises ValueError."""
    if address == "auto":
        return None
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"address = {address!r} must be 'auto' or HOST:PORT with a port in [1, 65535]")
    return host, int(port)


def add_backend_arguments(ap: argparse.ArgumentParser, *, workers: int | None = 2) -> None:
    """``--backend``, ``--address``, ``--max-retries`` and (unless ``workers`` is None, for a CLI that
    has its own) ``--workers`` for an experiment's command line."""
    ap.add_argument("--backend", choices=BACKENDS, default="process",
                    help="where the independent jobs run (default: a local process pool)")
    ap.add_argument("--address", default=None,
                    help="Ray only: 'auto' or HOST:PORT of a running cluster's head; without it a "
                         "local Ray instance with --workers CPUs is started and shut down at the end")
    if workers is not None:
        ap.add_argument("--workers", type=int, default=workers,
                        help=f"worker processes or local Ray CPUs (default {workers})")
    ap.add_argument("--max-retries", type=int, default=2,
                    help="times a job whose worker died is run again (default 2)")


def backend_from_args(a: argparse.Namespace) -> Backend:
    """The Backend of parsed :func:`add_backend_arguments`; a ValueError names the bad option."""
    return Backend(name=a.backend, workers=a.workers, address=a.address, max_retries=a.max_retries)


# ------------------------------------------------------------------------------------------------
# the worker side


def _init_worker() -> None:
    """One thread per worker for torch and BLAS, and the env registry in this process."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    import agents  # noqa: F401  (registers HydroServo-v0 and HydroServoResidual-v0 in this process)

    try:
        import torch
    except ImportError:  # a scripted-only job needs no torch
        return
    torch.set_num_threads(1)


def run_job(fn: Callable[[Job], Result], job: Job, prepare: bool = True) -> Result:
    """What a worker runs: the initialisation above (unless ``prepare`` is False, for a job that
    needs neither the registry nor torch), then ``fn(job)``."""
    if prepare:
        _init_worker()
    return fn(job)


def warm_numba_cache() -> None:
    """Compile (or load) the kernels once in the driver, so that workers on this machine load them.

    A 20 ms C1 rollout and a few residual-env steps touch every kernel the jobs use."""
    import gymnasium as gym

    import hydro_env  # noqa: F401
    from agents.policy import ScriptedPolicy

    env = gym.make("HydroServo-v0", scenario="example3")
    policy = ScriptedPolicy("C1", env)
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        obs, *_ = env.step(policy.predict(obs)[0])
    env.close()
    renv = gym.make("HydroServoResidual-v0", scenario="example3")
    renv.reset(seed=0)
    for _ in range(2):
        renv.step(renv.action_space.sample() * 0.0)
    renv.close()


# ------------------------------------------------------------------------------------------------
# the driver side


def _load_result(path: Path) -> Result | None:
    """A finished job's result, or None when it is absent; a corrupt file is named, not ignored."""
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: a finished job's result file is not valid JSON ({e}); remove it to "
                         "run that job again") from None


def run_jobs(fn: Callable[[Job], Result], jobs: Sequence[Job], backend: Backend, *,
             result_path: Callable[[Job], Path] | None = None,
             on_result: Callable[[Job, Result, bool], None] | None = None,
             warm: Callable[[], None] | None = warm_numba_cache, prepare: bool = True) -> list[Result]:
    """Run ``fn`` on every job and return the results in the order of ``jobs``.

    ``result_path(job)``: where a finished job's result is kept; jobs whose file exists are not run
    again. ``on_result(job, result, reused)`` is called once per job as it finishes (``reused``: loaded
    from its file), for progress reports. ``warm`` runs in the driver before the first dispatch;
    ``prepare``: initialise each worker (:func:`run_job`)."""
    from hydro_env.atomic import atomic_write_json  # here, so that light workers stay light

    results: list[Result | None] = [None] * len(jobs)
    pending: list[int] = []
    for i, job in enumerate(jobs):
        r = _load_result(result_path(job)) if result_path is not None else None
        if r is None:
            pending.append(i)
        else:
            results[i] = r
            if on_result is not None:
                on_result(job, r, True)

    def finish(i: int, r: Result) -> None:
        if result_path is not None:
            atomic_write_json(result_path(jobs[i]), r)
        results[i] = r
        if on_result is not None:
            on_result(jobs[i], r, False)

    if pending:
        if warm is not None:
            warm()
        if backend.name == "ray":
            _run_ray(fn, jobs, pending, backend, finish, prepare)
        else:
            _run_process(fn, jobs, pending, backend, finish, prepare)
    missing = [jobs[i] for i, r in enumerate(results) if r is None]
    if missing:  # cannot happen unless a backend lost a job silently; never return a short list
        raise RuntimeError(f"{len(missing)} jobs returned no result, the first: {missing[0]!r}")
    return results  # type: ignore[return-value]


def pool_context() -> Any:
    """The process pool's start method: a fork server where the platform has one (Linux, macOS), which
    imports :mod:`agents.worker_preload` once and forks the workers from that clean process
    (fresh processes, as with spawn, without spawn's 3.5 CPU-s of imports in each); spawn elsewhere."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return get_context("spawn")
    ctx = get_context("forkserver")
    ctx.set_forkserver_preload(["agents.worker_preload"])
    return ctx


def _run_process(fn: Callable[[Job], Result], jobs: Sequence[Job], pending: list[int],
                 backend: Backend, finish: Callable[[int, Result], None], prepare: bool) -> None:
    """A process pool (:func:`pool_context`); a dead worker breaks the whole pool, so the unfinished
    jobs go to a new one.

    Every job still unfinished when the pool broke is charged one retry (the pool cannot tell which
    worker died)."""
    attempts = dict.fromkeys(pending, 0)
    todo = list(pending)
    while todo:
        broken = False
        before = set(multiprocessing.active_children())
        with _sigterm_raises(), ProcessPoolExecutor(max_workers=min(backend.workers, len(todo)),
                                                    mp_context=pool_context()) as ex:
            try:
                futures = {ex.submit(run_job, fn, jobs[i], prepare): i for i in todo}
                while futures:
                    done, _ = wait(futures, return_when=FIRST_COMPLETED)
                    for fut in done:
                        i = futures.pop(fut)
                        try:
                            r = fut.result()
                        except BrokenProcessPool:
                            broken = True
                            continue
                        finish(i, r)
                        todo.remove(i)
                    if broken:
                        break
            except BaseException:  # stopped (SIGTERM, SIGINT): the executor's exit would wait for the jobs
                ex.shutdown(wait=False, cancel_futures=True)
                _end_processes(set(multiprocessing.active_children()) - before)
                raise
        if broken:
            for i in todo:
                attempts[i] += 1
                if attempts[i] > backend.max_retries:
                    raise RuntimeError(f"job {jobs[i]!r}: its worker process died {attempts[i]} times "
                                       f"(max_retries = {backend.max_retries})")


@contextmanager
def _sigterm_raises() -> Iterator[None]:
    """SIGTERM raises SystemExit in the driver while the pool runs, so that it can end its workers
    (SIGTERM's default ends the driver alone and leaves them running). A handler of the caller's own,
    or a driver outside the main thread (where no handler can be set), is left as it is."""
    if threading.current_thread() is not threading.main_thread() \
            or signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        yield
        return

    def stop(signum: int, frame: Any) -> None:
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _end_processes(processes: set[Any], grace_s: float = 5.0) -> None:
    """SIGTERM to each of the pool's workers, then SIGKILL to those still alive after ``grace_s``."""
    for p in processes:
        p.terminate()
    for p in processes:
        p.join(grace_s)
        if p.is_alive():
            p.kill()
            p.join()


def _ray_connect(backend: Backend) -> bool:
    """Join or start Ray; True when this call started a local instance (to shut down at the end)."""
    try:
        import ray
    except ImportError:
        raise ImportError("--backend ray needs Ray: pip install -e \".[distributed]\"") from None
    if ray.is_initialized():
        return False
    if backend.address is None:
        ray.init(num_cpus=backend.workers, include_dashboard=False, log_to_driver=False,
                 configure_logging=False)
        return True
    hostport = parse_address(backend.address)
    if hostport is None:  # 'auto': Ray's own lookup, which fails at once when no cluster runs here
        try:
            ray.init(address="auto", log_to_driver=False, configure_logging=False)
        except ConnectionError as e:
            raise ConnectionError(f"--address auto: no running Ray cluster found on this machine ({e}); "
                                  "start one with `ray start --head` or leave --address out") from None
        return False
    try:  # Ray itself retries an unreachable head for about a minute: refuse within seconds instead
        socket.create_connection(hostport, timeout=RAY_CONNECT_TIMEOUT_S).close()
    except OSError as e:
        raise ConnectionError(f"--address {backend.address}: cannot reach a Ray head there within "
                              f"{RAY_CONNECT_TIMEOUT_S:.0f} s ({e}); is `ray start --head` running?"
                              ) from None
    ray.init(address=backend.address, log_to_driver=False, configure_logging=False)
    return False


def _run_ray(fn: Callable[[Job], Result], jobs: Sequence[Job], pending: list[int],
             backend: Backend, finish: Callable[[int, Result], None], prepare: bool) -> None:
    import ray

    started = _ray_connect(backend)
    try:
        # max_retries covers worker deaths only; an exception raised by fn is not retried
        remote = ray.remote(num_cpus=1, max_retries=backend.max_retries)(run_job)
        fn_ref = ray.put(fn)
        refs = {remote.remote(fn_ref, jobs[i], prepare): i for i in pending}
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                i = refs.pop(ref)
                try:
                    r = ray.get(ref)
                except ray.exceptions.RayTaskError as e:
                    raise e.as_instanceof_cause() from None
                finish(i, r)
    finally:
        if started:
            ray.shutdown()

