"""agents.evaluation.evaluate: every kind of policy scores through it with the suite summaries'
figures (bit for bit where the same episode was scored before), and bad input is one line."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from agents.evaluation import (
    AGGREGATE_KEYS,
    RESULT_KEYS,
    PolicyError,
    ResidualAgent,
    evaluate,
    scripted_result,
)
from agents.integral_action import IntegralLoop
from agents.sac import agent_config
from hydro_env.suites import load, load_data

ROOT = Path(__file__).resolve().parent.parent
RUN = ROOT / "results" / "generalization" / "runs" / "SAC-residual-ref-on-loop" / "seed0"


def zero_act(obs: np.ndarray) -> np.ndarray:
    """A user's act(obs) -> action, importable as tests.test_evaluate_api:zero_act."""
    return np.zeros(1, dtype=np.float32)


def _one_line(e: pytest.ExceptionInfo) -> str:
    msg = str(e.value)
    assert "\n" not in msg and msg
    return msg


def _az(summary: dict, name: str) -> list[float]:
    return [c["results"][name]["Az"] for c in summary["conditions"]]


def test_a_callable_scores_as_the_zero_controller_does():
    s = evaluate(zero_act, limit=2, name="mine")
    assert set(s) == {"suite", "conditions", "aggregate", "action_cost"} and s["suite"] == "envelope-v0"
    assert set(s["aggregate"]["mine"]) == set(AGGREGATE_KEYS)
    for c in s["conditions"]:
        assert set(c) == {"id", "scenario", "results"} and set(c["results"]["mine"]) == set(RESULT_KEYS)
    scs, conds = load("envelope-v0")[:2], load_data("envelope-v0")["conditions"][:2]
    # a = 0 on the env is the compiled "zero" controller (u = 0), the same episode bit for bit
    assert s["conditions"][0]["results"]["mine"] == scripted_result("zero", scs[0], conds[0]["seed"])
    assert _az(s, "mine")[1] == scripted_result("zero", scs[1], conds[1]["seed"])["Az"]
    assert s["action_cost"]["n"] == 2 * 10_000 and s["action_cost"]["median_us"] > 0
    assert _az(evaluate("tests.test_evaluate_api:zero_act", limit=2, name="mine"), "mine") == _az(s, "mine")


def test_a_registered_controller_equals_the_committed_suite_summary():
    committed = json.loads((ROOT / "results" / "envelope" / "envelope-v0" / "summary.json").read_text())
    s = evaluate("C1", limit=3)
    for got, want in zip(s["conditions"], committed["conditions"][:3]):
        assert got["id"] == want["id"] and got["results"]["C1"] == want["results"]["C1"]
        assert got["scenario"] == want["scenario"]


def test_a_run_folder_reproduces_its_committed_job_result():
    s = evaluate(RUN, limit=1, name="run")
    want = json.loads((RUN / "job_result.json").read_text())["suites"]["envelope-v0"][0]
    assert s["conditions"][0]["results"]["run"] == {k: want[k] for k in RESULT_KEYS}
    assert s["action_cost"]["n"] == 1000  # the agent acts every 10 ms


def test_a_residual_agent_with_its_base_reproduces_the_integral_loop():
    cfg = agent_config("sac-residual-ref", overrides={
        "observation": "deployable", "base_controller": "C1-AW", "error_mean_s": 1.0,
        "reference_filter_hz": 5.0})
    s = evaluate(ResidualAgent(make_policy=IntegralLoop(6.0).policy, config=cfg), limit=1, name="loop")
    committed = json.loads((ROOT / "results" / "integral-loop" / "summary.json").read_text())
    want = committed["suites"]["envelope-v0"]["conditions"][0]["Az"]["C1-AW + integral loop"]
    assert _az(s, "loop")[0] == want


def _tiny_sac(observation: str):
    from stable_baselines3 import SAC

    env = gym.make("HydroServo-v0", observation=observation)
    return SAC("MlpPolicy", env, buffer_size=10, learning_starts=1, seed=0, device="cpu",
               policy_kwargs={"net_arch": [8, 8]})


def test_an_sb3_model_and_its_zip_score_alike(tmp_path):
    model = _tiny_sac("full")
    model.save(tmp_path / "mine.zip")
    a = evaluate(model, limit=1, name="m")
    b = evaluate(tmp_path / "mine.zip", limit=1, name="m")
    assert a["conditions"] == b["conditions"] and np.isfinite(_az(a, "m")[0])


@pytest.mark.costly(6)
def test_a_model_for_another_observation_layout_is_refused(tmp_path):
    model = _tiny_sac("deployable")
    with pytest.raises(PolicyError) as e:
        evaluate(model, limit=1, name="m")
    assert "observes shape (11,)" in _one_line(e) and "(14,)" in str(e.value)
    model.save(tmp_path / "dep.zip")
    with pytest.raises(PolicyError, match="another observation layout"):
        evaluate(str(tmp_path / "dep.zip"), limit=1)
    assert evaluate(model, limit=1, name="m", observation="deployable")["conditions"]


@pytest.mark.parametrize("act, what", [(lambda o: np.zeros(2), "shape (2,)"),
                                       (lambda o: np.array([np.nan]), "not finite"),
                                       (lambda o: "left", "not numeric")])
def test_bad_actions_are_one_line_errors(act, what):
    with pytest.raises(PolicyError) as e:
        evaluate(act, limit=1, name="bad")
    msg = _one_line(e)
    assert what in msg and "policy bad on envelope-v0/" in msg and "action 1" in msg


@pytest.mark.parametrize("policy, suite, what", [
    (zero_act, "envelope-v9", "suite = 'envelope-v9'"),
    ("C9", "envelope-v0", "'C9' is none of"),
    ("no/such/model.zip", "envelope-v0", "does not exist"),
    ("tests.nothing_here:act", "envelope-v0", "does not import"),
    ("tests.test_evaluate_api:nothing", "envelope-v0", "has no 'nothing'"),
    (42, "envelope-v0", "policy 42 is none of"),
])
def test_bad_policies_and_suites_are_one_line_errors(policy, suite, what):
    with pytest.raises(PolicyError) as e:
        evaluate(policy, suite, limit=1)
    assert what in _one_line(e)


def test_a_folder_without_config_and_a_non_model_zip_are_refused(tmp_path):
    with pytest.raises(PolicyError, match="without config.json"):
        evaluate(tmp_path, limit=1)
    bad = tmp_path / "x.zip"
    bad.write_text("not a zip")
    with pytest.raises(PolicyError, match="not a saved SB3/SBX model"):
        evaluate(bad, limit=1)
    with pytest.raises(PolicyError, match="exactly one of"):
        ResidualAgent()
