"""Test configuration: under CI (CI=true), hypothesis draws the same examples on every run, so that a
red build can be reproduced; locally it explores new examples each time. The two expensive experiment
runs (the paper reproduction with its figures, a quick benchmark) are made once per session and
shared by the tests that read them; under pytest-xdist (the README's ``-n 2``, with ``--dist
loadgroup`` from pyproject.toml) the tests that read one of them run in one worker, so that each is
still made once.

Under xdist with a cold numba cache (a fresh clone, or sources just edited), every worker would
compile the same kernels at the same time, and so would the processes the experiments spawn; so the
controller compiles the common kernels once, in one process, while the workers collect the tests, and
the workers wait for it before their first test (the SBX group's tests excepted: NO_WARMUP_WAIT). A
serial run compiles lazily, as before.

JAX (the SBX backend's tests) compiles each new model's jitted functions again, since a model's
networks are part of the functions' cache key; XLA's persistent compilation cache (set below, before
anything imports JAX) turns each repeat into a lookup: the SBX tests take 34 s instead of 75 s on a
cold cache. The cache is keyed by the compiled program, JAX's version and the machine, and lives
beside the numba cache (``hydro_env.jit``), in ``~/.cache/hydroservo/jax`` (``$XDG_CACHE_HOME``
when set), so that a fresh clone on the same machine reuses it; an environment that already sets
``JAX_COMPILATION_CACHE_DIR`` keeps its own."""

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI", "").lower() == "true":
    settings.load_profile("ci")

ROOT = Path(__file__).resolve().parent.parent
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:  # inherited by the workers and their subprocesses
    _cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "hydroservo" / "jax"
    os.environ["JAX_COMPILATION_CACHE_DIR"] = str(_cache)
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"  # SBX's functions take 0.1-3 s each
# the shared runs (session fixtures below; module fixtures of test_generalization, test_damaged_inputs,
# test_selection and test_policy_file) and about how many seconds each takes to make on an idle
# 2-core machine (for the order of the work, below). A module fixture whose tests were split between
# the two workers was made in both (snap_run, tiny_run: 2-4 s each)
SHARED_RUNS = {"reproduction": 14.0, "quick_benchmark": 15.0, "tiny_benchmark": 12.0, "family_run": 1.0,
               "snap_run": 2.0, "tiny_run": 3.0}
WARMUP = "HYDROSERVO_TEST_WARMUP"  # the warm-up's "done" file, for the xdist workers
WARMUP_SCRIPT = """
import sys
from pathlib import Path
try:
    import numpy as np
    from agents.controller import make_controller
    from agents.rollout import rollout
    from agents.job_backend import warm_numba_cache
    from hydro_env.scenarios import make_scenario
    from hydro_env.vector_env import HydroServoVectorEnv
    warm_numba_cache()  # the env's and the residual env's kernels
    sc = make_scenario("mismatch_valve", duration=0.03)  # the batch rollout, general plant loop
    rollout(make_controller("C1", sc), sc, seed=0)
    vec = HydroServoVectorEnv(num_envs=2, duration=0.03)  # the batch env's kernels
    vec.reset(seed=0)
    vec.step(np.zeros(vec.action_space.shape, dtype=vec.action_space.dtype))
finally:  # done, also when it failed: the tests then compile what they need and report any error
    Path(sys.argv[1]).touch()
"""


def pytest_configure(config):
    """On the xdist controller: start the warm-up (see the module docstring). With a warm cache it
    only loads the kernels, and is done before the workers have collected the tests."""
    distributed = bool(getattr(config.option, "numprocesses", None))  # -n N, N >= 1
    jit_off = "1" in (os.environ.get("HYDROSERVO_DISABLE_JIT"), os.environ.get("NUMBA_DISABLE_JIT"))
    if hasattr(config, "workerinput") or not distributed or jit_off or WARMUP in os.environ:
        return
    done = Path(tempfile.mkdtemp(prefix="hydroservo-warmup-")) / "done"
    config._hydroservo_warmup = subprocess.Popen(
        [sys.executable, "-c", WARMUP_SCRIPT, str(done)], cwd=ROOT,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.environ[WARMUP] = str(done)  # inherited by the workers, started after this hook


def pytest_unconfigure(config):
    proc = getattr(config, "_hydroservo_warmup", None)
    if proc is not None:
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        shutil.rmtree(Path(os.environ.pop(WARMUP)).parent, ignore_errors=True)


# the groups whose tests do not wait for the warm-up: the SBX tests spend most of a cold start in
# JAX's compiler, so their worker compiles the few kernels it needs itself, on the core the warm-up
# leaves idle, instead of waiting for all of them
NO_WARMUP_WAIT = ("sbx",)
_warmed = False


@pytest.fixture(autouse=True)
def _numba_warmup(request):
    """In an xdist worker: before its first test outside NO_WARMUP_WAIT, wait until the controller's
    warm-up is done (at most 5 minutes)."""
    global _warmed
    done = os.environ.get(WARMUP)
    if _warmed or not done or _group(request.node) in NO_WARMUP_WAIT:
        return
    deadline = time.monotonic() + 300
    while not Path(done).exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    _warmed = True


def _group(item) -> str:
    mark = item.get_closest_marker("xdist_group")
    return (mark.args[0] if mark.args else mark.kwargs["name"]) if mark else item.nodeid


# the estimated cost [s, idle 2-core machine] from which a work unit counts as an integration test
INTEGRATION_S = 5.0


def pytest_collection_modifyitems(config, items):
    """Each test that reads a shared run joins that run's xdist group (one worker per group under
    ``--dist loadgroup``; without xdist the marker does nothing). Then the work units (a group, or a
    single test) are ordered by their estimated cost, the costliest first (the ``costly`` marks and
    the shared runs' costs; the rest keep their order): xdist hands units out in this order, and a
    30 s unit left for last would leave the other worker idle."""
    for item in items:
        for name in SHARED_RUNS:
            if name in getattr(item, "fixturenames", ()):
                item.add_marker(pytest.mark.xdist_group(name))
    cost: dict[str, float] = dict.fromkeys(SHARED_RUNS, 0.0)
    for item in items:
        mark = item.get_closest_marker("costly")
        cost[_group(item)] = cost.get(_group(item), 0.0) + (float(mark.args[0]) if mark else 0.0)
    for name, seconds in SHARED_RUNS.items():
        cost[name] += seconds
    for item in items:  # a unit of 5 s or more is an end-to-end run: -m "not integration" leaves it out
        if cost[_group(item)] >= INTEGRATION_S:
            item.add_marker(pytest.mark.integration)
    items.sort(key=lambda item: -cost[_group(item)])  # stable: equal costs keep their order


@pytest.fixture(scope="session")
def reproduction(tmp_path_factory):
    """``python -m experiments.reproduce_paper --out DIR``, with figures, once per session."""
    from experiments import reproduce_paper

    out = tmp_path_factory.mktemp("reproduce")
    reproduce_paper.main(["--out", str(out)])
    return out


@pytest.fixture(scope="session")
def quick_benchmark(tmp_path_factory):
    """``python -m experiments.benchmark --quick --out DIR --workers 1 --scenarios example3`` once
    per session: (summary, DIR). One scenario and one worker process: the smoke run checks the
    pipeline, not the scenarios (15 CPU-s instead of 28 for both on two workers)."""
    from experiments import benchmark

    out = tmp_path_factory.mktemp("benchmark")
    return benchmark.main(["--out", str(out), "--quick", "--workers", "1", "--scenarios", "example3"]), out
