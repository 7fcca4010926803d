"""Residual agents on top of C1: exact C1 at zero action, channels, bounds, agent period."""

from __future__ import annotations

import numpy as np
import pytest

from agents.controller import make_controller
from agents.residual import ResidualEnv, make_residual_env
from agents.rollout import L_E, L_U, rollout
from agents.sac import make_agent
from agents.training import make_training_env
from hydro_env.measurement import M_F1, M_F2

SHORT = {"duration": 1.0, "steady_window": (0.5, 1.0)}


def _errors(env, act, seed=5):
    obs, _ = env.reset(seed=seed)
    es, us = [], []
    while True:
        obs, _, terminated, truncated, info = env.step(act(obs))
        es.append(env.last_block[:, 0].copy())
        us.append(env.last_block[:, 1].copy())
        if terminated or truncated:
            return np.concatenate(es), np.concatenate(us), terminated


@pytest.mark.parametrize("agent", ["sac-residual", "sac-residual-ref"])
def test_untrained_deterministic_agent_reproduces_c1_exactly(agent):
    env = make_training_env(agent, "example3", scenario_overrides=SHORT)
    model = make_agent(agent, env, seed=0)
    act = lambda obs: model.predict(obs, deterministic=True)[0]  # noqa: E731
    e, u, _ = _errors(env, act)
    sc = env.base_env.scenario
    tr = rollout(make_controller("C1", sc), sc, seed=5)
    assert np.array_equal(e, tr[L_E][1:]) and np.array_equal(u, tr[L_U][:-1])


@pytest.mark.parametrize("channel", ["voltage", "reference"])
def test_nonzero_residual_changes_the_command(channel):
    env = make_residual_env("example3", channel=channel, **SHORT)
    e0, u0, _ = _errors(env, lambda o: np.zeros(1))
    e1, u1, _ = _errors(env, lambda o: np.full(1, 0.5))
    assert not np.array_equal(u0, u1) and not np.array_equal(e0, e1)


def test_voltage_authority_is_scaled_to_c1s_command():
    env = make_residual_env("example3", channel="voltage", **SHORT)
    assert 0.01 < env.authority_V < 2.0  # tenths of a volt in example3, not volts
    e0, u0, _ = _errors(env, lambda o: np.zeros(1))
    e1, u1, _ = _errors(env, lambda o: np.ones(1))
    # a = 1 adds exactly the authority (no saturation in example3 at these levels), first period
    assert u1[0] - u0[0] == pytest.approx(env.authority_V)


def test_reference_correction_stays_inside_bounds_and_is_bounded():
    env = make_residual_env("example3", channel="reference",
                            residual_kwargs={"ref_amplitude": 0.5, "ref_bound_margin": 0.05}, **SHORT)
    env.reset(seed=0)
    for _ in range(100):
        _, _, terminated, truncated, info = env.step(np.ones(1))
        meas = env.base_env.measurement
        yd_shaped = meas[4] + info["reference_correction"]
        assert -meas[M_F1] < yd_shaped < meas[M_F2]
        assert info["reference_correction"] <= 0.5
        if terminated or truncated:
            break


def test_agent_period_holds_the_action():
    env = make_residual_env("example3", channel="voltage", agent_period=0.01, **SHORT)
    env.reset(seed=0)
    env.step(np.zeros(1))
    assert env.last_block.shape == (10, 2)
    assert env.base_env.time == pytest.approx(0.01)
    with pytest.raises(ValueError, match="agent_period"):
        make_residual_env("example3", agent_period=0.0015)


def test_pure_channel_has_no_base_controller():
    env = make_residual_env("example3", channel="none", **SHORT)
    env.reset(seed=0)
    env.step(np.full(1, 0.3))
    assert np.allclose(env.last_block[:, 1], 3.0)


def test_residual_env_rejects_bad_actions_and_envs():
    env = make_residual_env("example3", **SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan]))
    import gymnasium as gym

    with pytest.raises(TypeError, match="HydroServo"):
        ResidualEnv(gym.make("Pendulum-v1"))
    with pytest.raises(ValueError, match="channel"):
        make_residual_env("example3", channel="torque")


def test_residual_env_pickles_and_reset_clears_state():
    import copy
    import pickle

    env = make_residual_env("example3", channel="reference", **SHORT)
    env.reset(seed=3)
    for _ in range(20):
        env.step(np.full(1, 0.7))
    clone = pickle.loads(pickle.dumps(env))
    twin = copy.deepcopy(env)
    a = [env.step(np.full(1, -0.2))[0] for _ in range(5)]
    b = [clone.step(np.full(1, -0.2))[0] for _ in range(5)]
    c = [twin.step(np.full(1, -0.2))[0] for _ in range(5)]
    assert all(np.array_equal(x, y) and np.array_equal(x, z) for x, y, z in zip(a, b, c))
    env.reset(seed=3)
    assert np.all(env._d == 0.0) and np.all(env.c1.state == 0.0) and env._prev_a == 0.0
