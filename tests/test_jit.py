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


def _run(out: Path, disable: bool) -> np.ndarray:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    env["HYDROSERVO_DISABLE_JIT"] = "1" if disable else "0"
    subprocess.run([sys.executable, "-c", SCRIPT, str(out)], cwd=REPO, env=env, check=True,
                   timeout=300)
    return np.load(out)


def test_plain_python_kernels_equal_compiled(tmp_path):
    compiled = _run(tmp_path / "jit.npy", disable=False)
    python = _run(tmp_path / "py.npy", disable=True)
    assert compiled.shape == (31, 11)
    assert np.ptp(compiled[:, 1]) > 0.0  # the plant moved
    np.testing.assert_array_equal(compiled, python)
