"""The kernels run as plain Python (HYDROSERVO_DISABLE_JIT=1) give the compiled results bit for bit."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
SCRIPT = """
import sys
import numpy as np
from agents.controller import make_controller
from agents.rollout import rollout
from hydro_env.scenarios import make_scenario
# valve lag, friction and mismatch on: the general integration loop; noise on
sc = make_scenario("mismatch_valve", duration=0.03)
tr = rollout(make_controller("C1", sc), sc, seed=3)
np.save(sys.argv[1], tr.log[: tr.n_steps + 1])
"""


def _start(out: Path, disable: bool) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    env["HYDROSERVO_DISABLE_JIT"] = "1" if disable else "0"
    return subprocess.Popen([sys.executable, "-c", SCRIPT, str(out)], cwd=REPO, env=env)


def test_plain_python_kernels_equal_compiled(tmp_path):
    # both processes at once: each is mostly its imports (the plain-Python one never reads numba's cache)
    runs = {disable: _start(tmp_path / f"{disable}.npy", disable) for disable in (False, True)}
    try:
        assert [p.wait(timeout=300) for p in runs.values()] == [0, 0]
    finally:
        for p in runs.values():
            if p.poll() is None:
                p.kill()
    compiled, python = (np.load(tmp_path / f"{disable}.npy") for disable in (False, True))
    assert compiled.shape == (31, 11)
    assert np.ptp(compiled[:, 1]) > 0.0  # the plant moved
    np.testing.assert_array_equal(compiled, python)
