"""Damaged inputs, resume safety and small defects (issue 29, items 3, 5, 6, 8, 9, 10, 11, 12): each a
one-line refusal naming the file and what is wrong, nothing written or changed."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from agents.residual import make_residual_env
from hydro_env import suites
from hydro_env.measurement import M_V


# ----------------------------------------------------------------------------- item 9: frozen suites
@pytest.fixture
def suite_dir(tmp_path: Path, monkeypatch) -> Path:
    d = tmp_path / "suite_data"
    shutil.copytree(suites.DATA_DIR, d)
    monkeypatch.setattr(suites, "DATA_DIR", d)
    return d


def _edit_condition(d: Path, index: int, edit) -> str:
    p = d / "envelope-v0.json"
    data = json.loads(p.read_text())
    edit(data["conditions"][index])
    p.write_text(json.dumps(data, indent=1) + "\n")
    return data["conditions"][index]["id"]


@pytest.mark.parametrize("damage", ["missing", "empty", "truncated", "not an object"])
def test_a_missing_or_damaged_suite_file_is_one_line_naming_it(suite_dir, damage):
    p = suite_dir / "envelope-v0.json"
    if damage == "missing":
        p.unlink()
    elif damage == "empty":
        p.write_text("")
    elif damage == "truncated":
        p.write_bytes(p.read_bytes()[:5000])
    else:
        p.write_text("[1, 2]")
    with pytest.raises(suites.SuiteFileError) as e:
        suites.load("envelope-v0")
    assert str(p) in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("edit", [lambda c: c["draw"]["overrides"].__setitem__("y0", 0.001),
                                  lambda c: c.__setitem__("seed", c["seed"] + 1),
                                  lambda c: c["draw"].pop("reference")],
                         ids=["y0", "seed", "reference deleted"])
def test_an_edited_condition_is_caught_by_its_digest_naming_file_and_condition(suite_dir, edit):
    cid = _edit_condition(suite_dir, 3, edit)
    with pytest.raises(suites.SuiteFileError, match=r"condition " + cid + ": its fields do not match") as e:
        suites.load("envelope-v0")
    assert str(suite_dir / "envelope-v0.json") in str(e.value)
    assert "numpy" not in str(e.value)  # not diagnosed as a changed random stream


def test_a_condition_without_a_field_is_named(suite_dir):
    cid = _edit_condition(suite_dir, 5, lambda c: c.pop(suites.CONDITION_DIGEST))
    with pytest.raises(suites.SuiteFileError, match=r"condition " + cid + ": the fields .* are wanted"):
        suites.load_data("envelope-v0")


def test_the_committed_suites_carry_a_digest_of_every_condition():
    for name in suites.SUITES:
        for c in suites.load_data(name)["conditions"]:
            assert c[suites.CONDITION_DIGEST] == suites.condition_digest(c)


# ----------------------------------------------------------------------------- item 12: NaN hold
def test_the_residual_envs_base_controller_holds_a_nan_measurement_and_counts_it():
    """The compiled block (agents.residual) holds the last finite value too, and says so in info."""
    env = make_residual_env("example3")
    env.reset(seed=0)
    for _ in range(5):
        *_, info = env.step(np.zeros(1))
    assert info["measurement_held"] == 0
    env.unwrapped.sim.meas[M_V] = math.nan  # the next period's measurement: a dropout of v
    *_, info = env.step(np.zeros(1))
    assert info["measurement_held"] == 1 and env.c1.held_periods == 1
    assert math.isfinite(info["u_base"]) and info["u_base"] != 0.0
    assert np.isfinite(env.c1.state).all()
    *_, info = env.step(np.zeros(1))
    assert info["measurement_held"] == 0 and math.isfinite(info["u_base"])
