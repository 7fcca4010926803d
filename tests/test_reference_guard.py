"""The reference-envelope guard (agents.reference_guard): its rates against closed forms and a quadrature,
the envelope bounds every draw it was measured on, and the guarded env gives the agent's action
inside the envelope and the loop outside it, bit for bit."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import quad

import hydro_env  # noqa: F401  (registers HydroServo-v0)
from agents.evaluation import PolicyError, RunEvaluator, evaluate
from agents.reference_guard import (
    GUARD_STAT_KEYS,
    GuardConfig,
    GuardedEnv,
    ReferenceEnvelope,
    guard_config,
    guard_weights,
    reference_rates,
    training_envelope,
)
from agents.residual import ResidualEnv
from hydro_env.families import get_family
from hydro_env.multisine import MultiSineReference
from hydro_env.reference import SineReference, reference_from_dict
from hydro_env.scenarios import make_scenario
from tests.residual_play import play


def test_rates_of_a_sine_are_its_closed_form() -> None:
    """Over a whole period, the sampled RMS of A w cos and A w^2 sin is A w / sqrt 2 and A w^2 / sqrt 2."""
    a, w = 0.012, 2.0 * math.pi  # a 1 s period: the default window holds exactly one
    ref = SineReference(amplitude=a, omega=w, phase=0.3, rise_time=1e-3)
    rates = reference_rates(ref, 5.0, GuardConfig())
    assert rates.shape == (500, 2)
    np.testing.assert_allclose(rates[100:, 0], a * w / math.sqrt(2.0), rtol=1e-9)
    np.testing.assert_allclose(rates[100:, 1], a * w**2 / math.sqrt(2.0), rtol=1e-9)


def test_rates_of_a_multisine_match_a_quadrature() -> None:
    """The preview window's RMS, sampled every millisecond, against scipy's quad of the squared derivatives
    over [t, t + window] (the window not a period of the signal)."""
    ref = MultiSineReference(amplitudes=(0.01, 0.004), omegas=(2.1, 7.3), phases=(0.2, -1.0), rise_time=0.5)
    cfg = GuardConfig(window_s=0.7, period_s=1e-3)
    rates = reference_rates(ref, 3.0, cfg)
    for t in (0.0, 0.9, 2.5):
        k = int(round(t / cfg.period_s))
        for j in (1, 2):
            ms, _ = quad(lambda s, j=j: ref(s)[j] ** 2, t, t + cfg.window_s, limit=200, epsabs=0,
                         epsrel=1e-10)
            assert rates[k, j - 1] == pytest.approx(math.sqrt(ms / cfg.window_s), rel=3e-3)


def test_weights_fall_from_one_to_zero_across_the_fade() -> None:
    env = ReferenceEnvelope(0.1, 0.4, "test", GuardConfig(fade=0.25))
    rates = np.array([[0.05, 0.1], [0.1, 0.4], [0.1125, 0.1], [0.125, 0.1], [0.05, 0.45], [0.2, 0.9]])
    np.testing.assert_allclose(guard_weights(rates, env), [1.0, 1.0, 0.5, 0.0, 0.5, 0.0], atol=1e-12)


def test_the_envelope_bounds_its_draws_and_is_reached() -> None:
    cfg = GuardConfig(draws=40)
    env = training_envelope("example3-random", cfg)
    fam = get_family("example3-random")
    refs = [reference_from_dict(fam.draw(np.random.default_rng(cfg.seed0 + s))["reference"])
            for s in range(cfg.draws)]
    peaks = np.array([reference_rates(r, 10.0, cfg).max(axis=0) for r in refs])
    assert np.all(peaks <= env.limits())
    np.testing.assert_array_equal(peaks.max(axis=0), env.limits())  # the largest, not a bound above it
    assert training_envelope("example3-random", GuardConfig(draws=40)) == env  # deterministic


@pytest.mark.parametrize("bad, word", [({"fade": 0.0}, "fade"), ({"window_s": 0.005}, "window_s"),
                                       ({"draws": 0}, "draws"), ({"period_s": 2.0}, "period_s")])
def test_bad_settings_are_refused(bad: dict, word: str) -> None:
    with pytest.raises(ValueError, match=word):
        GuardConfig(**bad)
    with pytest.raises(TypeError, match="guard"):
        guard_config("yes")


def _loop_env(ref: SineReference) -> ResidualEnv:
    sc = make_scenario("example3", reference=ref)
    return ResidualEnv(gym.make("HydroServo-v0", scenario=sc, observation="deployable"), channel="reference",
                       base_controller="C1-AW", error_mean_s=0.2, integral_prior_gain=2.0)


ENVELOPE = ReferenceEnvelope(0.05, 0.3, "test", GuardConfig())
SLOW = SineReference(amplitude=0.01, omega=2.0, rise_time=1.0)  # RMS rates 0.014 m/s, 0.028 m/s^2
FAST = SineReference(amplitude=0.02, omega=8.0, rise_time=0.01)  # 0.11 m/s, 0.9 m/s^2: outside


def test_inside_the_envelope_the_agent_acts_bit_for_bit() -> None:
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, 150)
    plain = play(_loop_env(SLOW), actions)
    env = GuardedEnv(_loop_env(SLOW), ENVELOPE)
    guarded = play(env, actions)
    assert np.array_equal(plain[0], guarded[0]) and np.array_equal(plain[1], guarded[1])
    assert env.episode_stats() == {"guard_weight_mean": 1.0, "guard_rate": 0.0}
    assert set(env.episode_stats()) == set(GUARD_STAT_KEYS)


def test_outside_the_envelope_the_loop_acts_bit_for_bit() -> None:
    actions = np.random.default_rng(1).uniform(-1.0, 1.0, 150)
    loop = play(_loop_env(FAST), np.zeros(150))
    env = GuardedEnv(_loop_env(FAST), ENVELOPE)
    guarded = play(env, actions)
    assert np.array_equal(loop[0], guarded[0]) and np.array_equal(loop[1], guarded[1])
    assert env.episode_stats()["guard_rate"] == 1.0 and env.last_weight == 0.0
    # and the agent's actions do matter here without the guard (the test can fail)
    assert not np.array_equal(loop[0], play(_loop_env(FAST), actions)[0])


def test_in_the_fade_the_action_is_scaled_by_the_weight() -> None:
    """At a weight w in (0, 1), the guarded step is the plain step of w a."""
    half = ReferenceEnvelope(0.11 / 1.1, 10.0, "test", GuardConfig(fade=0.2))  # ~0.11 m/s: w about 0.5
    a = np.full(60, 0.8)
    env = GuardedEnv(_loop_env(FAST), half)
    guarded = play(env, a)
    w = env.last_weight
    assert 0.0 < w < 1.0
    rates = reference_rates(FAST, 10.0, half.config)
    ws = guard_weights(rates, half)[:60]
    plain = play(_loop_env(FAST), np.array([np.float32(wk * np.float32(0.8)) for wk in ws]))
    assert np.array_equal(plain[0], guarded[0])


def test_the_guard_refuses_what_it_cannot_guard() -> None:
    with pytest.raises(TypeError, match="ResidualEnv"):
        GuardedEnv(gym.make("HydroServo-v0"), ENVELOPE)
    with pytest.raises(ValueError, match="period_s"):
        GuardedEnv(_loop_env(SLOW), ReferenceEnvelope(0.05, 0.3, "test", GuardConfig(period_s=0.02)))
    with pytest.raises(PolicyError, match="guard"):
        evaluate("C1-AW", "envelope-v0", limit=1, guard=True)


def test_the_guard_is_silent_on_the_training_suite_and_acts_off_it() -> None:
    """envelope-v0 is drawn from the family the envelope is measured on: the weight is 1 at every agent
    step of every condition. envelope-ood-v0's faster references are not all inside."""
    from hydro_env.suites import load

    env = training_envelope("envelope-random")

    def weights(suite: str) -> list[np.ndarray]:
        return [guard_weights(reference_rates(sc.reference, sc.duration, env.config), env)
                for sc in load(suite)]

    assert all(np.all(w == 1.0) for w in weights("envelope-v0"))
    assert any(np.any(w < 1.0) for w in weights("envelope-ood-v0"))


def test_a_latched_weight_never_rises_again() -> None:
    rates = np.array([[0.05, 0.1], [0.1125, 0.1], [0.05, 0.1], [0.2, 0.1], [0.05, 0.1]])
    fade = ReferenceEnvelope(0.1, 0.4, "test", GuardConfig(fade=0.25))
    latched = ReferenceEnvelope(0.1, 0.4, "test", GuardConfig(fade=0.25, latch=True))
    np.testing.assert_allclose(guard_weights(rates, fade), [1.0, 0.5, 1.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(guard_weights(rates, latched), [1.0, 0.5, 0.5, 0.0, 0.0], atol=1e-12)


@pytest.mark.costly(8)
def test_the_fresh_draws_study_plays_every_mode(tmp_path) -> None:
    """experiments.studies.guard_fresh_draws on one fresh draw (where the guard acts): its guarded
    episode is RunEvaluator(guard=True)'s, the latch changes nothing where the weight never rises, the
    loop's median against itself is 0, the agent at 1 times its action is the agent bit for bit and at
    0.5 another, and the file holds what the call returns."""
    import json

    from experiments.studies import guard_fresh_draws as study

    group = (Path(__file__).resolve().parents[1] / "results" / "generalization-loop-activity-300k" / "runs"
             / "SAC-residual-ref-on-loop-activity-300k")
    out = tmp_path / "g.json"
    res = study.main(["--runs", str(group), "--draws", "1", "--scale", "1,0.5", "--out", str(out)])
    f = res["fresh"]
    assert f["modes"] == [*study.MODES, "scaled-1", "scaled-0.5"]
    assert f["scaled-1_Az"] == f["agent_Az"] and f["scaled-0.5_Az"] != f["agent_Az"]
    assert json.loads(out.read_text())["fresh"]["agent_Az"] == f["agent_Az"]
    assert len(f["agent_Az"]) == 5 and f["loop"]["median_vs_loop_seed_mean"] == 0.0
    sc = study.draw_scenario(study.OOD_FAMILY, study.SEED0)
    envelope = training_envelope("envelope-random")
    w = guard_weights(reference_rates(sc.reference, sc.duration, GuardConfig()), envelope)
    assert 0.0 < f["guard_steady_weight"][0] < 1.0 or w.min() < 1.0  # the guard acts on this draw
    assert f["guarded_Az"] != f["agent_Az"]
    if np.all(np.diff(w) <= 0.0):  # a weight that never rises: the latch changes nothing, bit for bit
        assert f["latched_Az"] == f["guarded_Az"]
    # the study's guarded episode is RunEvaluator(guard=True)'s
    (m,) = RunEvaluator(group / "seed0", guard=True).evaluate(sc, [study.SEED0])
    assert f["guarded_Az"][0] == [m["Az"]]
    assert res["suites"]["envelope-v0"]["touched"] == 0


def test_a_non_finite_action_reaches_the_supervisor_as_it_came() -> None:
    """Guarded outside the supervisor, a NaN action where the guard scales (w < 1) is the supervisor's to
    replace, as without the guard: the step gives the fallback, and its periods are finite."""
    from agents.supervisor import SupervisedEnv

    env = GuardedEnv(SupervisedEnv(_loop_env(FAST)), ENVELOPE)
    env.reset(seed=2)
    for _ in range(5):
        obs, _, terminated, _, info = env.step(np.array([np.nan], dtype=np.float32))
        assert env.last_weight == 0.0 and np.all(np.isfinite(obs)) and np.all(np.isfinite(env.last_block))
        assert not terminated
    with pytest.raises(ValueError):  # and without a supervisor the env refuses it, guard or not
        plain = GuardedEnv(_loop_env(FAST), ENVELOPE)
        plain.reset(seed=2)
        plain.step(np.array([np.nan], dtype=np.float32))


@pytest.mark.parametrize("text", ["0", "1.5", "0.5,0.5", "x"])
def test_the_fresh_draws_study_refuses_a_bad_scale(text: str) -> None:
    from experiments.studies.guard_fresh_draws import scale_list

    with pytest.raises(argparse.ArgumentTypeError, match=r"outside the allowed range \(0, 1\]|K once") as e:
        scale_list(text)
    assert "\n" not in str(e.value)
