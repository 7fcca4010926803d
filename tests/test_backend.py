"""The job backends of the experiments: order, resumption, retries, errors, and the same figures on
the process pool and on Ray."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path
from typing import Any

import pytest

from agents.job_backend import Backend, parse_address, run_jobs


def square(job: dict[str, Any]) -> dict[str, Any]:
    """A job that dies by SIGKILL the first time when asked to (a flag file marks the first try)."""
    if job.get("die_once") and not os.path.exists(job["flag"]):
        Path(job["flag"]).write_text("tried")
        os.kill(os.getpid(), signal.SIGKILL)
    if job.get("die_always"):
        os.kill(os.getpid(), signal.SIGKILL)
    if job.get("raise"):
        raise ArithmeticError(f"job {job['x']} raised")
    return {"x": job["x"], "y": job["x"] ** 2}


def worker_state(job: dict[str, Any]) -> dict[str, Any]:
    """What a pool worker holds before its job runs (with prepare=False: nothing initialised it)."""
    import sys

    return {"pid": os.getpid(), "modules": [m in sys.modules for m in ("torch", "agents", "jax")],
            "omp": os.environ.get("OMP_NUM_THREADS")}


def sleeper(job: dict[str, Any]) -> dict[str, Any]:
    """A job that marks its worker's pid in a file, then runs far longer than any test waits."""
    Path(job["dir"], f"{os.getpid()}.pid").write_text("running")
    time.sleep(600)
    return {}


def evaluate_c1(job: dict[str, Any]) -> dict[str, Any]:
    """A tiny real job: C1 on example3 for 0.3 s, through the env (needs the registry in the worker)."""
    from agents.evaluation import evaluate_scripted

    metrics, _ = evaluate_scripted("C1", "example3", [job["seed"]], duration=0.3, steady_window=(0.1, 0.3))
    return metrics[0]


@pytest.mark.parametrize("kw, match", [
    ({"name": "dask"}, "name = 'dask': the backend is one of"),
    ({"workers": 0}, r"workers = 0 must be an integer in \[1, inf\)"),
    ({"workers": True}, "workers = True"),
    ({"max_retries": -1}, "max_retries = -1"),
    ({"address": "auto"}, "needs backend 'ray'"),
    ({"name": "ray", "address": "localhost"}, "must be 'auto' or HOST:PORT"),
    ({"name": "ray", "address": "h:70000"}, "port in"),
])
def test_backend_rejects_bad_settings(kw: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Backend(**kw)


def test_parse_address() -> None:
    assert parse_address("auto") is None
    assert parse_address("10.0.0.1:6379") == ("10.0.0.1", 6379)


def test_results_in_job_order_and_each_reported_once(tmp_path: Path) -> None:
    seen: list[tuple[int, bool]] = []
    jobs = [{"x": i} for i in (5, 3, 1, 4)]
    res = run_jobs(square, jobs, Backend("process", 2), warm=None, prepare=False,
                   on_result=lambda j, r, reused: seen.append((j["x"], reused)))
    assert [r["y"] for r in res] == [25, 9, 1, 16]
    assert sorted(seen) == [(1, False), (3, False), (4, False), (5, False)]


def test_finished_jobs_are_not_run_again(tmp_path: Path) -> None:
    jobs = [{"x": i, "dir": str(tmp_path / f"j{i}")} for i in range(3)]
    path = lambda j: Path(j["dir"]) / "result.json"  # noqa: E731
    # job 1 finished in an earlier run, with a result that square() would not give
    path(jobs[1]).parent.mkdir(parents=True)
    path(jobs[1]).write_text(json.dumps({"x": 1, "y": -7}))
    reused = []
    res = run_jobs(square, jobs, Backend("process", 1), result_path=path, warm=None, prepare=False,
                   on_result=lambda j, r, again: reused.append(again))
    assert [r["y"] for r in res] == [0, -7, 4]
    assert sorted(reused) == [False, False, True]
    assert json.loads(path(jobs[2]).read_text()) == {"x": 2, "y": 4}   # kept for the next restart
    # everything finished: a restart runs nothing (a job that would raise is never called)
    res2 = run_jobs(square, [{**j, "raise": True} for j in jobs], Backend("process", 1),
                    result_path=path, warm=None, prepare=False)
    assert res2 == res


def test_a_corrupt_result_file_is_named(tmp_path: Path) -> None:
    (tmp_path / "result.json").write_text("{half")
    with pytest.raises(ValueError, match="result.json.*not valid JSON"):
        run_jobs(square, [{"x": 1}], Backend("process", 1), result_path=lambda j: tmp_path / "result.json",
                 warm=None, prepare=False)


def test_a_dead_worker_is_retried_and_reported_once(tmp_path: Path) -> None:
    flag = tmp_path / "tried"
    jobs = [{"x": 2}, {"x": 3, "die_once": True, "flag": str(flag)}]
    calls: list[int] = []
    res = run_jobs(square, jobs, Backend("process", 2), warm=None, prepare=False,
                   on_result=lambda j, r, reused: calls.append(j["x"]))
    assert flag.exists()                      # the first try really died
    assert [r["y"] for r in res] == [4, 9]
    assert sorted(calls) == [2, 3]


def test_pool_workers_are_fresh_processes_forked_with_the_heavy_modules_loaded() -> None:
    """On Linux the pool forks its workers from a fork server that imported torch and the project
    once (agents.worker_preload), with one BLAS/OpenMP thread, and never JAX; each worker is a
    process of its own, not this one."""
    import multiprocessing

    from agents.job_backend import pool_context

    if "forkserver" not in multiprocessing.get_all_start_methods():
        assert pool_context().get_start_method() == "spawn"
        return
    assert pool_context().get_start_method() == "forkserver"
    (r,) = run_jobs(worker_state, [{}], Backend("process", 1), warm=None, prepare=False)
    assert r["pid"] != os.getpid()
    assert r["modules"] == [True, True, False] and r["omp"] == "1"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}").exists() and "zombie" not in Path(f"/proc/{pid}/status").read_text()


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads a process's state in /proc (Linux)")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_stopped_driver_ends_its_workers(tmp_path: Path, sig: signal.Signals) -> None:
    """`kill PID` (or SIGINT to the driver alone) stops the driver and its pool's running jobs with it:
    SIGTERM's default would end the driver only and leave its workers training, orphaned."""
    import subprocess
    import sys

    # the driver gets Python's own SIGINT handler, as one started from a terminal has: a child inherits an
    # ignored SIGINT (from a test runner's worker where some library ignored it, or from `cmd &` in a
    # script), and Python then installs none, so SIGINT would not reach it at all
    code = ("import signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
            f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
            "from test_backend import sleeper; from agents.job_backend import Backend, run_jobs; "
            f"run_jobs(sleeper, [{{'dir': {str(tmp_path)!r}, 'i': i}} for i in range(2)], "
            "Backend('process', 2), warm=None, prepare=False)")
    driver = subprocess.Popen([sys.executable, "-c", code], cwd=Path(__file__).parent.parent,
                              stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while len(list(tmp_path.glob("*.pid"))) < 2 and time.monotonic() < deadline:
            time.sleep(0.1)
        workers = [int(f.stem) for f in tmp_path.glob("*.pid")]
        assert len(workers) == 2 and all(_alive(w) for w in workers)
        driver.send_signal(sig)
        driver.wait(timeout=30)
        t0 = time.monotonic()
        while any(_alive(w) for w in workers) and time.monotonic() - t0 < 10:
            time.sleep(0.1)
        assert not [w for w in workers if _alive(w)], "the driver's workers outlived it"
        assert driver.returncode != 0
    finally:
        driver.kill()
        for f in tmp_path.glob("*.pid"):
            try:
                os.kill(int(f.stem), signal.SIGKILL)
            except ProcessLookupError:
                pass


def test_a_worker_that_keeps_dying_gives_up() -> None:
    with pytest.raises(RuntimeError, match="died 2 times"):
        run_jobs(square, [{"x": 1, "die_always": True}], Backend("process", 1, max_retries=1), warm=None,
                 prepare=False)


def test_a_raising_job_is_not_retried() -> None:
    with pytest.raises(ArithmeticError, match="job 7 raised"):
        run_jobs(square, [{"x": 7, "raise": True}], Backend("process", 1), warm=None, prepare=False)


def test_unreachable_ray_address_is_refused_within_seconds() -> None:
    pytest.importorskip("ray")
    t0 = time.perf_counter()
    with pytest.raises(ConnectionError, match="127.0.0.1:9"):
        run_jobs(square, [{"x": 1}], Backend("ray", 1, address="127.0.0.1:9"), warm=None, prepare=False)
    assert time.perf_counter() - t0 < 30


@pytest.mark.costly(15)
def test_ray_and_process_give_identical_figures() -> None:
    pytest.importorskip("ray")
    jobs = [{"seed": s} for s in (0, 1)]
    # one worker each: the comparison is of the figures, and each worker process costs an import
    on_pool = run_jobs(evaluate_c1, jobs, Backend("process", 1))
    on_ray = run_jobs(evaluate_c1, jobs, Backend("ray", 1), warm=None)
    assert on_pool == on_ray
    assert on_pool[0]["Az"] != on_pool[1]["Az"]   # the seeds differ, so the comparison means something
