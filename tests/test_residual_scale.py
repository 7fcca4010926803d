"""agents.residual_scale: a residual agent at K times its action, against the env fed K a itself."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import hydro_env  # noqa: F401  (registers HydroServo-v0)
from agents.evaluation import PolicyError, RunEvaluator, evaluate, evaluate_policy
from agents.residual import ResidualEnv
from agents.residual_scale import ScaledEnv, check_scale
from hydro_env.families import draw_scenario
from hydro_env.reference import SineReference
from hydro_env.scenarios import make_scenario
from tests.residual_play import play

GROUP = (Path(__file__).resolve().parents[1] / "results" / "generalization-loop-activity-300k" / "runs"
         / "SAC-residual-ref-on-loop-activity-300k")


def _loop_env() -> ResidualEnv:
    sc = make_scenario("example3", reference=SineReference(amplitude=0.01, omega=2.0, rise_time=1.0))
    return ResidualEnv(gym.make("HydroServo-v0", scenario=sc, observation="deployable"), channel="reference",
                       base_controller="C1-AW", error_mean_s=0.2, integral_prior_gain=2.0)


@pytest.mark.parametrize("k", [1.0, 0.25, 0.3])
def test_the_scaled_env_is_the_env_fed_k_times_the_action(k: float) -> None:
    actions = np.random.default_rng(1).uniform(-1.0, 1.0, 120)
    scaled = play(ScaledEnv(_loop_env(), k), actions)
    # the wrapper's product: the float32 action times k in float64, then stored as float32
    fed = play(_loop_env(), (k * actions.astype(np.float32).astype(np.float64)).astype(np.float32))
    assert np.array_equal(scaled[0], fed[0]) and np.array_equal(scaled[1], fed[1])
    if k != 1.0:  # and it is another episode than the agent's own
        assert not np.array_equal(scaled[0], play(_loop_env(), actions)[0])


def test_a_non_finite_action_reaches_the_env_as_it_came() -> None:
    env = ScaledEnv(_loop_env(), 0.5)
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(np.array([np.nan], dtype=np.float32))


@pytest.mark.parametrize("bad", [0.0, -0.5, 1.5, float("nan")])
def test_a_scale_outside_0_1_is_refused_in_one_line(bad: float) -> None:
    with pytest.raises(ValueError, match=r"scale") as e:
        check_scale(bad)
    assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match=r"scale"):
        RunEvaluator(GROUP / "seed0", scale=bad)


def test_only_a_run_folder_is_scaled() -> None:
    with pytest.raises(PolicyError, match="scale: scales a run folder's agent, not a callable policy"):
        evaluate(lambda obs: np.zeros(1), limit=1, scale=0.5)


@pytest.mark.costly(4)
def test_a_scaled_run_is_its_agent_at_k_times_its_action() -> None:
    """RunEvaluator(scale=0.25) on a fresh off-distribution draw: the run's own env fed 0.25 times its
    agent's action (0.25 is exact in float32, so the two agree bit for bit)."""
    sc = draw_scenario("envelope-ood", 50_000)
    run = RunEvaluator(GROUP / "seed0")
    (m,) = evaluate_policy(run.env(sc), lambda obs: 0.25 * np.asarray(run.act(obs), dtype=np.float64),
                           [50_000])
    (scaled,) = RunEvaluator(GROUP / "seed0", scale=0.25).evaluate(sc, [50_000])
    assert scaled["Az"] == m["Az"]
    (plain,) = run.evaluate(sc, [50_000])
    assert plain["Az"] != m["Az"]
