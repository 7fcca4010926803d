"""HydroServo-v0 through gym.make: registration, actions, reward, episode end, info, seeding, copies."""

from __future__ import annotations

import copy
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest

import hydro_env
from hydro_env.env import HydroServoEnv
from hydro_env.reference import SineReference
from hydro_env.scenarios import SCENARIOS, example3

INFO_KEYS = {"error", "u", "u_requested", "saturated", "t", "margin"}


def make(scenario="example3", **kw):
    return gym.make("HydroServo-v0", scenario=scenario, **kw)


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_make_every_scenario(name):
    env = make(name)
    assert isinstance(env.unwrapped, HydroServoEnv) and env.unwrapped.scenario.name == name
    obs, info = env.reset(seed=0)
    assert obs.shape == (14,) and obs.dtype == np.float32 and env.observation_space.contains(obs)
    assert env.unwrapped.true_state[0] == env.unwrapped.scenario.y0
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and math.isfinite(reward)
        assert not terminated and not truncated
    assert info["t"] == pytest.approx(3 * env.unwrapped.scenario.control_period, rel=1e-12)


def test_package_exports():
    assert "HydroServo-v0" in gym.registry
    assert set(hydro_env.SCENARIOS) == set(SCENARIOS)
    assert hydro_env.make_scenario("example3") == example3()


@pytest.mark.parametrize("action,u,saturated", [
    (5.0, 10.0, True), (-5.0, -10.0, True), (1.0, 10.0, False), (-1.0, -10.0, False),
    (0.25, 2.5, False), (np.array([1.0000001]), 10.0, True), (np.float32(0.5), 5.0, False),
])
def test_action_saturation(action, u, saturated):
    env = make()
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.atleast_1d(action).astype(np.float64))
    assert info["u"] == pytest.approx(u, rel=1e-12) and info["saturated"] is saturated
    assert info["u_requested"] == pytest.approx(float(np.atleast_1d(action)[0]) * 10.0, rel=1e-7)
    assert env.unwrapped.true_state[4] == info["u"]  # the ideal valve holds the applied voltage
    # saturation changes what is applied: +5 and +1 give the same next state
    a, b = make(), make()
    a.reset(seed=1)
    b.reset(seed=1)
    assert np.array_equal(a.step([5.0])[0], b.step([1.0])[0])


@pytest.mark.parametrize("bad", [[math.nan], [math.inf], [-math.inf], np.array([np.nan], dtype=np.float32)])
def test_non_finite_action_raises(bad):
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN or inf"):
        env.unwrapped.step(bad)


@pytest.mark.parametrize("bad", [[0.1, 0.2], np.zeros((1, 1)), np.zeros(0), [[0.1], [0.2]]])
def test_wrong_shape_raises(bad):
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action has shape .*expected \(1,\)"):
        env.unwrapped.step(bad)


@pytest.mark.parametrize("bad", [np.array(["0.5"]), ["a"], "0.5", np.array([None], dtype=object), [object()]])
def test_non_numeric_dtype_raises(bad):
    env = make()
    env.reset(seed=0)
    with pytest.raises(TypeError, match="action must be a real number array"):
        env.unwrapped.step(bad)


def test_scalar_action_is_refused():
    """The action space is Box(shape=(1,)): a scalar (shape ()) is a wrong shape, as the README says
    (issue 29, item 11); its one-element array is the action."""
    env = make()
    env.reset(seed=0)
    want = r"^action has shape \(\); expected \(1,\), e\.g\. np\.array\(\[0\.3\]\)$"
    with pytest.raises(ValueError, match=want):
        env.unwrapped.step(0.3)
    assert env.unwrapped.step(np.array([0.3]))[4]["u"] == pytest.approx(3.0)


def test_reward_zero_for_zero_error_negative_otherwise():
    # zero reference, no disturbance, cylinder at rest: y = yd = 0 exactly; noise only on the observation
    env = make(reference=SineReference(amplitude=0.0), force_amp=0.0, flow_amp=0.0, duration=0.05)
    env.reset(seed=0)
    for _ in range(10):
        _, reward, _, _, info = env.step([0.0])
        assert info["error"] == 0.0 and reward == 0.0
    env = make(duration=0.2)
    env.reset(seed=0)
    scale = env.unwrapped.scenario.error_scale
    for _ in range(50):
        _, reward, _, _, info = env.step([0.1])
        assert info["error"] != 0.0 and reward < 0.0
        assert reward == pytest.approx(-math.log1p(abs(info["error"]) / scale), rel=1e-12)
        yd = env.unwrapped.scenario.reference(info["t"])[0]
        assert info["error"] == pytest.approx(env.unwrapped.true_state[0] - yd, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("action,side", [(1.0, "upper"), (-1.0, "lower")])
def test_termination_on_constraint(action, side):
    env = make()
    env.reset(seed=0)
    sc = env.unwrapped.scenario
    for steps in range(1, 2000):  # noqa: B007  (used after the loop)
        _, reward, terminated, truncated, info = env.step([action])
        if terminated or truncated:
            break
        assert info["margin"] > 0.0 and "termination" not in info
    assert terminated and not truncated and info["termination"] == "constraint"
    assert steps < 1000  # full valve reaches a bound within a second
    f1, _, f2, _ = sc.bounds(info["t"])
    y = env.unwrapped.true_state[0]
    assert info["margin"] <= 0.0 and (y >= f2 if side == "upper" else y <= -f1)
    assert reward == pytest.approx(-math.log1p(abs(info["error"]) / sc.error_scale) - sc.termination_penalty)
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.step([0.0])
    env.reset(seed=0)
    assert env.step([0.0])[2] is False  # reset makes the env usable again


def test_truncation_at_duration():
    env = make(duration=0.05)
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, terminated, truncated, info = env.step([0.0])
        steps += 1
        assert INFO_KEYS <= info.keys()
        if terminated or truncated:
            break
    assert steps == 50 and truncated and not terminated and info["termination"] == "time"
    assert info["t"] == pytest.approx(0.05, rel=1e-12)


def test_info_every_step_and_types():
    env = make(duration=0.2)
    obs, info = env.reset(seed=0)
    assert {"t", "error", "margin"} <= info.keys() and info["t"] == 0.0
    rng = np.random.default_rng(0)
    for k in range(1, 201):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1.5, 1.5, 1))
        assert INFO_KEYS <= info.keys()
        assert all(isinstance(info[key], float) for key in ("error", "u", "t", "margin"))
        assert info["t"] == pytest.approx(k * 1e-3, rel=1e-12)
        assert env.observation_space.contains(obs)
        if terminated or truncated:
            break
    assert k == 200 and truncated


def _rollout(env, seed, n=100, action_seed=7):
    obs, _ = env.reset(seed=seed)
    acts = np.random.default_rng(action_seed).uniform(-1, 1, (n, 1))
    seq = [obs]
    for a in acts:
        seq.append(env.step(a)[0])
    return np.array(seq)


def test_seeding_reproducible_with_noise():
    a = _rollout(make("example3", duration=0.2), seed=123)
    b = _rollout(make("example3", duration=0.2), seed=123)
    c = _rollout(make("example3", duration=0.2), seed=124)
    assert np.array_equal(a, b)  # bit-identical
    assert not np.array_equal(a, c)
    assert np.all(a[:, 0] != c[:, 0])  # the measured error differs at every sample
    # the noise is in the measurement only: the true plant is seed-independent
    ea, eb = make("example3", duration=0.2), make("example3", duration=0.2)
    _rollout(ea, seed=1)
    _rollout(eb, seed=2)
    assert np.array_equal(ea.unwrapped.true_state, eb.unwrapped.true_state)


def test_noise_free_scenario_does_not_depend_on_seed():
    a = _rollout(make("example3", duration=0.2, sigma_y=0.0, sigma_v=0.0, sigma_p1=0.0, sigma_p2=0.0), seed=1)
    b = _rollout(make("example3", duration=0.2, sigma_y=0.0, sigma_v=0.0, sigma_p1=0.0, sigma_p2=0.0), seed=2)
    assert np.array_equal(a, b)


def test_measurement_and_observation_layout():
    env = make("example3", duration=0.2, sigma_y=0.0, sigma_v=0.0, sigma_p1=0.0, sigma_p2=0.0)
    env.reset(seed=0)
    sc = env.unwrapped.scenario
    for _ in range(30):
        obs, *_ = env.step([0.4])
    m = env.unwrapped.measurement
    x = env.unwrapped.true_state
    t = env.unwrapped.time
    assert np.array_equal(m[:4], x[:4])  # noise off: measurement = true state
    assert tuple(m[4:7]) == pytest.approx(sc.reference(t), rel=1e-12)
    assert tuple(m[7:11]) == pytest.approx(sc.bounds(t), rel=1e-12)
    assert m[11] == pytest.approx(0.03, rel=1e-12)
    ys, es = sc.y_scale, sc.error_scale
    e = x[0] - m[4]
    expected = {0: math.copysign(math.log1p(abs(e) / es), e), 2: x[0] / ys, 3: m[4] / ys,
                6: (x[0] + m[7]) / ys, 7: (m[9] - x[0]) / ys, 8: (x[2] - 3.5e6) / 3.5e6,
                9: (x[3] - 3.5e6) / 3.5e6, 10: math.sin(math.pi * t), 11: math.cos(math.pi * t),
                12: t / 0.2, 13: 0.4}
    for i, val in expected.items():
        assert obs[i] == pytest.approx(val, rel=1e-6, abs=1e-6), i
    assert len(env.unwrapped.measurement_fields) == m.size


def test_noisy_measurement_is_noisy_but_close():
    env = make("example3", duration=0.2)
    env.reset(seed=0)
    diffs = []
    for _ in range(100):
        env.step([0.1])
        diffs.append(env.unwrapped.measurement[0] - env.unwrapped.true_state[0])
    sigma = np.std(diffs)
    assert 1e-5 < sigma < 4e-5  # sigma_y = 2e-5 m


def test_reset_y0_option():
    env = make()
    obs, info = env.reset(seed=0, options={"y0": 0.2})
    assert env.unwrapped.true_state[0] == 0.2
    assert info["margin"] == pytest.approx(0.3)  # F2(0) = 0.5
    env.reset(seed=0)
    assert env.unwrapped.true_state[0] == 0.0  # the option does not stick


def test_render_rgb_array():
    env = make(duration=0.05, render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(20):
        env.step([0.5])
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    assert img.shape[0] > 100 and img.shape[1] > 100 and img.std() > 0
    assert make(duration=0.05).unwrapped.render() is None


def test_pickle_and_deepcopy_mid_episode():
    env = make("mismatch_valve", duration=0.2)
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for a in rng.uniform(-1, 1, (40, 1)):
        env.step(a)
    clones = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    actions = rng.uniform(-1, 1, (60, 1))
    results = []
    for e in [env, *clones]:
        results.append([e.step(a) for a in actions])
    for other in results[1:]:
        for (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) in zip(results[0], other):
            assert np.array_equal(o1, o2) and r1 == r2 and te1 == te2 and tr1 == tr2 and i1 == i2
    # the copies are independent: stepping the copy did not move the original twice
    assert env.unwrapped.time == pytest.approx(0.1) and clones[0].unwrapped.time == pytest.approx(0.1)


def test_observation_is_clipped_to_the_space():
    # a 1 pm error scale: symlog(e / error_scale) of a 0.1 m error is 25.3, beyond OBS_LIMIT = 20
    env = make(error_scale=1e-12, duration=0.5)
    env.reset(seed=0)
    for _ in range(200):
        obs, *_ = env.step([1.0])
    assert abs(env.unwrapped.true_state[0] - env.unwrapped.measurement[4]) > 0.05
    assert obs[0] == 20.0 and obs[1] == 20.0 and env.observation_space.contains(obs)
