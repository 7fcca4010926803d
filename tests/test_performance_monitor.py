"""The performance monitor (agents.performance_monitor): its window peak against a brute-force loop,
its decisions on error sequences built by hand (trip, probe, keep off, give back, refractory time,
latch), and the monitored env plays the agent's action or 0 as it says, bit for bit."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import hydro_env  # noqa: F401  (registers HydroServo-v0)
from agents.evaluation import PolicyError, RunEvaluator, evaluate
from agents.performance_monitor import (
    MONITOR_STAT_KEYS,
    OFF,
    ErrorLevel,
    MonitorConfig,
    MonitoredEnv,
    MonitorState,
    error_level,
    measured_error,
    monitor_config,
    window_peak,
)
from agents.residual import ResidualEnv
from hydro_env.families import get_family
from hydro_env.family import scenario_from_draw
from hydro_env.reference import SineReference
from hydro_env.scenarios import make_scenario

GROUP = (Path(__file__).resolve().parents[1] / "results" / "generalization-loop-activity-300k" / "runs"
         / "SAC-residual-ref-on-loop-activity-300k")


def test_the_window_peak_is_a_brute_force_loop_s() -> None:
    rng = np.random.default_rng(0)
    e = rng.uniform(0.0, 1e-4, 300)
    t = (np.arange(300) + 1) * 0.01
    cfg = MonitorConfig(window_s=0.07, start_s=1.2)
    n = 7
    want = max(e[k - n + 1:k + 1].mean() for k in range(n - 1, 300) if t[k] >= 1.2 - 1e-12)
    assert window_peak(e, t, cfg) == pytest.approx(want, rel=1e-12)
    assert window_peak(e[:5], t[:5], cfg) == 0.0  # no whole window
    assert window_peak(e, t, MonitorConfig(start_s=10.0)) == 0.0  # none ends after start_s


def _state(**kw) -> MonitorState:
    cfg = MonitorConfig(window_s=0.05, probe_s=0.1, start_s=0.1, refractory_s=0.2, **kw)  # 5 and 10 steps
    return MonitorState(ErrorLevel(1e-5, "test", cfg))


def _feed(state: MonitorState, errors: list[float], k0: int = 0) -> list[bool]:
    return [state.update(e, (k0 + k + 1) * 0.01) for k, e in enumerate(errors)]


def test_a_small_error_never_trips_and_none_trips_before_start_s() -> None:
    s = _state()
    assert all(_feed(s, [2e-5] * 300)) and s.probes == 0  # 2 x level: below trip = 3
    s = _state()
    assert all(_feed(s, [1.0] * 9)) and s.probes == 0  # huge, but t < start_s = 0.1 s
    assert s.update(1.0, 0.1) is False and s.probes == 1  # the first step at start_s trips


def test_a_probe_that_lowers_the_error_keeps_the_residual_off() -> None:
    s = _state()
    acts = _feed(s, [1e-5] * 20 + [1e-3] * 5)  # the window's mean: 2.08e-4 > 3e-5 at the first 1e-3
    assert all(acts[:20]) and not any(acts[20:])
    during = _feed(s, [1e-6] * 10, k0=25)  # the loop alone: the error falls below 0.5 x 2.08e-4
    assert not any(during) and s.state == OFF
    assert not any(_feed(s, [1e-9] * 50, k0=35))  # off for the rest, whatever the error
    assert s.probes == 1


def test_a_probe_that_does_not_lower_the_error_gives_the_agent_back_after_refractory_time() -> None:
    s = _state()
    _feed(s, [1e-4] * 10)  # trips at t = 0.1 s (step 10)
    during = _feed(s, [0.6e-4] * 10, k0=10)  # 0.6 x: not below keep = 0.5
    assert not any(during[:9]) and during[9] is True and s.state == "armed"
    after = _feed(s, [1e-4] * 25, k0=20)  # above trip again, but inside refractory_s = 0.2 s
    assert all(after[:19]) and after[19] is False and s.probes == 2  # re-trips at t = 0.4 s


def test_the_latch_keeps_the_loop_from_the_first_trip() -> None:
    s = _state(latch=True)
    acts = _feed(s, [1e-5] * 20 + [1e-3] * 5 + [1e-9] * 50)
    assert all(acts[:20]) and not any(acts[20:]) and s.state == OFF and s.probes == 1


@pytest.mark.parametrize("name, bad", [("trip", 0.5), ("keep", 0.0), ("keep", 1.5), ("probe_s", 0.01),
                                       ("window_s", 1e-3), ("draws", 0), ("start_s", -1.0),
                                       ("refractory_s", -0.1)])
def test_bad_settings_are_refused_by_name(name: str, bad: float) -> None:
    with pytest.raises(ValueError, match=name):
        MonitorConfig(**{name: bad})


def test_the_option_takes_true_false_or_settings() -> None:
    assert monitor_config(False) is None and monitor_config(None) is None
    assert monitor_config(True) == MonitorConfig()
    with pytest.raises(TypeError, match="monitor = 3"):
        monitor_config(3)


def _loop_env() -> ResidualEnv:
    sc = make_scenario("example3", reference=SineReference(amplitude=0.02, omega=8.0, rise_time=0.01))
    return ResidualEnv(gym.make("HydroServo-v0", scenario=sc, observation="deployable"), channel="reference",
                       base_controller="C1-AW", error_mean_s=0.2, integral_prior_gain=2.0)


def _play(env: gym.Env, actions: np.ndarray, seed: int = 4) -> tuple[np.ndarray, list[bool], list[float]]:
    obs, _ = env.reset(seed=seed)
    observations, acting, errors = [obs], [], []
    for a in actions:
        acting.append(getattr(env, "acting", True))
        obs, _, terminated, truncated, _ = env.step(np.array([a], dtype=np.float32))
        observations.append(obs)
        errors.append(abs(measured_error(env)))
        if terminated or truncated:
            break
    return np.array(observations), acting, errors


@pytest.mark.parametrize("latch", [False, True])
def test_the_monitored_env_plays_the_agent_or_the_loop_as_its_state_says(latch: bool) -> None:
    """Random actions under a level that trips: the episode is, bit for bit, the plain env's fed the
    agent's action where the monitor acts and 0 where it does not; its decisions are MonitorState's
    on the measured errors; a level that never trips gives the plain episode itself."""
    actions = np.random.default_rng(3).uniform(-1.0, 1.0, 200)
    cfg = MonitorConfig(start_s=0.5, probe_s=0.1, refractory_s=0.2, latch=latch)
    env = MonitoredEnv(_loop_env(), ErrorLevel(2e-6, "test", cfg))
    monitored, acting, errors = _play(env, actions)
    assert not all(acting) and acting[:50] == [True] * 50  # it trips, and not before start_s
    effective = np.where(acting, actions[:len(acting)], 0.0)
    replay, _, _ = _play(_loop_env(), effective)
    assert np.array_equal(monitored, replay)
    state = MonitorState(ErrorLevel(2e-6, "test", cfg))
    assert [True] + [state.update(e, (k + 1) * 0.01) for k, e in enumerate(errors)][:-1] == acting
    stats = env.episode_stats()
    assert set(stats) == set(MONITOR_STAT_KEYS)
    assert stats["monitor_off_fraction"] == pytest.approx(1.0 - np.mean(acting))
    if latch:
        assert stats["monitor_latched"] == 1.0 and stats["monitor_probes"] == 1.0
    never = MonitoredEnv(_loop_env(), ErrorLevel(1.0, "test", cfg))
    assert np.array_equal(_play(never, actions)[0], _play(_loop_env(), actions)[0])
    assert never.episode_stats()["monitor_probes"] == 0.0


def test_the_level_is_the_largest_window_mean_over_the_draws() -> None:
    """error_level against the same episodes played here and a brute-force window mean."""
    cfg = MonitorConfig(draws=2, seed0=81_000, window_s=0.1)
    fam = get_family("envelope-random")

    def make_env(sc):
        return ResidualEnv(gym.make("HydroServo-v0", scenario=sc, observation="deployable"),
                           channel="reference", base_controller="C1-AW", error_mean_s=1.0,
                           integral_prior_gain=6.0)

    def act(obs):
        return np.array([0.3 * np.tanh(obs[0])], dtype=np.float32)

    level = error_level(make_env, act, "envelope-random", cfg)
    peaks = []
    for i in range(2):
        env = make_env(scenario_from_draw(fam.draw(np.random.default_rng(81_000 + i))))
        obs, _ = env.reset(seed=81_000 + i)
        e, t, done = [], [], False
        while not done:
            obs, _, term, trunc, info = env.step(act(obs))
            done = term or trunc
            e.append(abs(measured_error(env)))
            t.append(info["t"])
        peaks += [np.mean(e[k - 9:k + 1]) for k in range(9, len(e)) if t[k] >= 2.0 - 1e-12]
    assert level.level_m == pytest.approx(max(peaks), rel=1e-12) and level.family == "envelope-random"


@pytest.mark.costly(6)
def test_a_run_is_monitored_through_the_evaluation_seam() -> None:
    """RunEvaluator(monitor=...) measures the run's level and adds the monitor's figures; where the
    monitor never trips (a trip factor no error reaches) the episode is the unmonitored one."""
    sc = scenario_from_draw(get_family("envelope-random").draw(np.random.default_rng(40_000)))
    plain = RunEvaluator(GROUP / "seed0").evaluate(sc, [7])[0]
    run = RunEvaluator(GROUP / "seed0", monitor=MonitorConfig(draws=2, trip=1e6))
    assert run.level is not None and run.level.level_m > 0.0
    (m,) = run.evaluate(sc, [7])
    assert m["Az"] == plain["Az"] and m["monitor_probes"] == 0.0 and m["monitor_off_fraction"] == 0.0
    with pytest.raises(PolicyError, match="monitor"):
        evaluate("C1-AW", "envelope-v0", limit=1, monitor=True)
