"""A residual agent on a base that is a Python object (the MPC): agents.residual.python_block against
the compiled residual_block, the MPC alone at a = 0, the estimator told the applied command, and
the refusals of what needs a compiled base."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hydro_env  # noqa: F401  (registers HydroServo-v0)
from agents.controller import make_controller
from agents.hyperparams import ResidualSACConfig
from agents.mpc import S_ULAST
from agents.policy import ScriptedPolicy
from agents.residual import CHANNEL_CODE, ResidualEnv, python_block, residual_block
from agents.supervisor import Supervisor
from hydro_env.families import draw_scenario
from tests.residual_play import play

SCENARIO = draw_scenario("envelope-random", 40_001)


def _env(channel: str, base: str, **kw) -> ResidualEnv:
    env = gym.make("HydroServo-v0", scenario=SCENARIO, observation="deployable")
    return ResidualEnv(env, channel=channel, base_controller=base, **kw)


@pytest.mark.parametrize("channel", ["reference", "voltage"])
def test_python_block_is_residual_block_on_a_compiled_law(channel: str) -> None:
    # one env's arrays after a few agent steps, copied for each block: the same periods either way
    env = _env(channel, "C1-AW", reward_window="steady")
    env.reset(seed=3)
    for a in (0.7, -0.4, 0.9):
        env.step(np.array([a], dtype=np.float32))
    base = env.base_env
    c, k0 = base.core, base.step_index
    normals = np.random.default_rng(5).standard_normal((40, 4))
    runs = []
    for block in ("compiled", "python"):
        sim = tuple(np.array(x, copy=True) for x in base.sim)
        ctrl = make_controller("C1-AW", base.scenario)
        ctrl.state[:], ctrl.held[:] = env.c1.state, env.c1.held
        d, scratch, trace = env.correction_state.copy(), np.zeros(1), np.zeros((40, 4))
        reward_k = (0, k0 + 25)  # the window closes inside the block
        args = (CHANNEL_CODE[channel], -0.6, 40, k0, c.model_args, c.episode_args, sim, normals)
        if block == "compiled":
            compiled = (ctrl.params, ctrl.state, ctrl.nominal, ctrl.held)
            out = residual_block(*args, compiled, env.block_settings, d, scratch, trace, reward_k)
        else:
            out = python_block(*args, ctrl, env.block_settings, d, scratch, trace, reward_k)
        runs.append((out, sim, ctrl.state.copy(), d, scratch, trace))
    (o1, s1, c1, d1, sc1, t1), (o2, s2, c2, d2, sc2, t2) = runs
    assert tuple(o1) == tuple(o2) and o1[1] == 40
    assert all(np.array_equal(a, b) for a, b in zip(s1, s2))
    assert np.array_equal(c1, c2) and np.array_equal(d1, d2) and np.array_equal(sc1, sc2)
    assert np.array_equal(t1, t2)
    if channel == "reference":  # the correction was live: the shaping ran
        assert np.abs(t1[:, 2]).max() > 0.0


def test_python_block_refuses_the_other_channels() -> None:
    env = _env("reference", "MPC")
    env.reset(seed=0)
    c = env.base_env.core
    with pytest.raises(ValueError, match="channel = 2"):
        python_block(2, 0.0, 1, 0, c.model_args, c.episode_args, tuple(env.base_env.sim), np.zeros((1, 4)),
                     env.c1, env.block_settings, np.zeros(2), np.zeros(1), np.zeros((1, 4)), (0, 10))


@pytest.mark.parametrize("channel", ["reference", "voltage"])
def test_the_mpc_base_at_zero_action_is_the_mpc_alone(channel: str) -> None:
    env = gym.make("HydroServo-v0", scenario=SCENARIO, observation="deployable")
    policy = ScriptedPolicy("MPC", env)
    obs, _ = env.reset(seed=7)
    errors, u = [], []
    for _ in range(600):
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        errors.append(env.unwrapped.true_state[0] - env.unwrapped.measurement[4])
        u.append(info["u"])
    blocks, _ = play(_env(channel, "MPC"), np.zeros(60), seed=7)
    assert blocks.shape == (600, 4)
    assert np.array_equal(blocks[:, 1], np.array(u))
    # the trace's error is the true error; the env's measurement[4] is yd (noise-free schedule)
    assert np.allclose(blocks[:, 0], errors, rtol=0.0, atol=1e-15)


def test_the_mpc_estimator_predicts_with_the_command_applied() -> None:
    env = _env("voltage", "MPC", authority_V=2.0)
    env.reset(seed=1)
    env.step(np.array([-0.8], dtype=np.float32))
    applied = env.last_block[-1, 1]
    assert abs(applied) < 10.0  # unsaturated: the residual's 1.6 V is in the applied command
    assert applied == pytest.approx(env.last_base_command + 2.0 * float(np.float32(-0.8)), abs=1e-12)
    assert env.c1.state[S_ULAST] == applied
    # and a move of the command changes what the MPC does next, against the same draw at a = 0
    zero = _env("voltage", "MPC", authority_V=2.0)
    zero.reset(seed=1)
    zero.step(np.zeros(1, dtype=np.float32))
    assert zero.c1.state[S_ULAST] == zero.last_block[-1, 1] != applied


def test_what_needs_a_compiled_base_refuses_the_mpc() -> None:
    with pytest.raises(ValueError, match="reward_baseline = 'base'.*'MPC' is not compiled"):
        _env("reference", "MPC", reward_baseline="base")
    with pytest.raises(ValueError, match="supervisor predicts.*'MPC' is not compiled"):
        Supervisor(_env("reference", "MPC"))
    with pytest.raises(ValueError, match="base_controller"):
        _env("reference", "MPC-oracle")  # the oracle is a reference, never a deployable base
    assert ResidualSACConfig(base_controller="MPC").base_controller == "MPC"
