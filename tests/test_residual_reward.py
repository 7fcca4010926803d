"""The residual env's training rewards: ``reward_window="steady"`` (only the steady window counts),
``reward_baseline="base"`` (minus the base controller's reward on a shadow plant with the same draw
and noise), ``action_penalty`` (minus lambda |a|) and ``reward_error_scales`` (the reward's error
scale), each checked against an independent
computation."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from agents.hyperparams import ResidualSACConfig
from agents.residual import ResidualEnv, make_residual_env
from agents.training import residual_env

SHORT = {"duration": 1.0, "steady_window": (0.5, 1.0)}


def _episode(channel: str, actions: np.ndarray, seed: int, family: str | None = None, **residual):
    kw = {"base_controller": "C1-AW", **residual}
    if family:
        env = ResidualEnv(gym.make("HydroServo-v0", family=family, observation="deployable", **SHORT),
                          channel=channel, **kw)
    else:
        env = make_residual_env("mismatch", channel=channel, observation="deployable",
                                residual_kwargs=kw, **SHORT)
    env.reset(seed=seed)
    rewards, errors, times = [], [], []
    for a in actions:
        _, r, terminated, truncated, info = env.step(np.array([a]))
        rewards.append(r)
        errors.append(env.last_block[:, 0].copy())
        times.append(info["t"])
        if terminated or truncated:
            break
    return np.array(rewards), errors, np.array(times), env


def test_the_steady_window_reward_is_the_tracking_reward_inside_the_window_only():
    """Per agent step, the mean over its 10 periods of -log(1 + |e| / e_s) for the periods ending
    at t in [0.5, 1.0] s, 0 for the others: from the errors the wrapper reports, with numpy."""
    actions = np.random.default_rng(3).uniform(-1, 1, 100)
    r, errors, times, env = _episode("reference", actions, seed=4, reward_window="steady")
    sc = env.base_env.scenario
    dt = sc.control_period
    for k, (rk, ek, tk) in enumerate(zip(r, errors, times, strict=True)):
        t_end = tk - dt * (len(ek) - 1 - np.arange(len(ek)))  # each period's end time
        inside = (t_end >= 0.5 - 1e-9) & (t_end <= 1.0 + 1e-9)
        want = np.sum(np.where(inside, -np.log1p(np.abs(ek) / sc.error_scale), 0.0)) / len(ek)
        assert rk == pytest.approx(want, rel=1e-12, abs=1e-15), k
    assert np.all(r[:49] == 0.0) and np.all(r[50:] < 0.0)  # t = 0.5 s ends step 50
    full, _, _, _ = _episode("reference", actions, seed=4)
    np.testing.assert_array_equal(r[50:], full[50:])  # inside the window, the usual reward


@pytest.mark.parametrize("channel", ["reference", "voltage"])
def test_the_base_baseline_is_the_reward_minus_the_base_alone_on_the_same_draw_and_noise(channel):
    """On a family (a new plant, start and reference at each reset) with noise: the reward is the
    usual reward of these actions minus the usual reward of a = 0 from the same seed, step by step;
    at a = 0 it is exactly 0."""
    actions = 0.5 * np.sin(np.arange(100) / 7.0)
    for seed in (11, 12):
        r, _, _, _ = _episode(channel, actions, seed, family="envelope-random", reward_baseline="base")
        mine, _, _, _ = _episode(channel, actions, seed, family="envelope-random")
        base, _, _, _ = _episode(channel, np.zeros(100), seed, family="envelope-random")
        n = min(len(r), len(base))
        np.testing.assert_allclose(r[:n], mine[:n] - base[:n], rtol=0, atol=1e-12)
        assert np.abs(mine - base[:len(mine)]).max() > 1e-3  # the actions changed the error
        zero, _, _, _ = _episode(channel, np.zeros(100), seed, family="envelope-random",
                                 reward_baseline="base")
        assert np.all(zero == 0.0)


def test_both_together_count_the_improvement_inside_the_window():
    actions = np.full(100, 0.4)
    r, _, _, _ = _episode("reference", actions, 5, reward_window="steady", reward_baseline="base")
    mine, _, _, _ = _episode("reference", actions, 5, reward_window="steady")
    base, _, _, _ = _episode("reference", np.zeros(100), 5, reward_window="steady")
    np.testing.assert_allclose(r, mine - base, rtol=0, atol=1e-12)
    assert np.all(r[:49] == 0.0) and np.abs(r[50:]).max() > 0.0


@pytest.mark.parametrize("prior", [{}, {"error_mean_s": 1.0, "integral_prior_gain": 6.0}])
def test_the_action_penalty_subtracts_lambda_times_the_agent_s_own_action(prior):
    """The same actions and seed with and without the penalty: the same trajectory (the reward
    does not reach the plant) and rewards that differ by exactly 0.3 |a| per step; on the loop,
    |a| is the agent's part, not the action applied."""
    actions = np.random.default_rng(5).uniform(-1, 1, 100)
    plain, e0, _, _ = _episode("reference", actions, seed=6, family="envelope-random", **prior)
    pen, e1, _, _ = _episode("reference", actions, seed=6, family="envelope-random", action_penalty=0.3,
                             **prior)
    for a, b in zip(e0, e1, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(plain - pen, 0.3 * np.abs(actions[:len(plain)]), rtol=0, atol=1e-12)


@pytest.mark.parametrize("prior", [{}, {"error_mean_s": 1.0, "integral_prior_gain": 6.0}])
def test_the_action_rate_penalty_subtracts_mu_times_the_change_of_the_agent_s_action(prior):
    """As the action penalty: the same trajectory, and rewards lower by exactly 0.2 |a_k - a_(k-1)|
    (a_(-1) = 0) per step, computed here with numpy on the actions given; both penalties add."""
    actions = np.random.default_rng(7).uniform(-1, 1, 100)
    plain, e0, _, _ = _episode("reference", actions, seed=6, family="envelope-random", **prior)
    pen, e1, _, _ = _episode("reference", actions, seed=6, family="envelope-random",
                             action_rate_penalty=0.2, **prior)
    both, _, _, _ = _episode("reference", actions, seed=6, family="envelope-random", action_penalty=0.3,
                             action_rate_penalty=0.2, **prior)
    for a, b in zip(e0, e1, strict=True):
        np.testing.assert_array_equal(a, b)
    rate = np.abs(np.diff(actions, prepend=0.0))[:len(plain)]
    np.testing.assert_allclose(plain - pen, 0.2 * rate, rtol=0, atol=1e-12)
    np.testing.assert_allclose(plain - both, 0.2 * rate + 0.3 * np.abs(actions[:len(plain)]), rtol=0,
                               atol=1e-12)


@pytest.mark.parametrize("window", ["episode", "steady"])
def test_the_rescaled_reward_is_the_log_error_on_the_smaller_scale(window):
    """With c = 0.01 on a family with noise and on the loop: the same trajectory as c = 1 (the reward
    does not reach the plant) and, per agent step, the mean over its periods that count of
    -log(1 + |e| / (c e_s)), from the errors the wrapper reports, with numpy; at c = 1 the reward is
    the environment's, bit for bit."""
    actions = np.random.default_rng(8).uniform(-1, 1, 100)
    prior = {"error_mean_s": 1.0, "integral_prior_gain": 6.0, "reward_window": window}
    plain, e0, times, env = _episode("reference", actions, seed=9, family="envelope-random", **prior)
    r, e1, _, _ = _episode("reference", actions, seed=9, family="envelope-random", reward_error_scales=0.01,
                           **prior)
    one, _, _, _ = _episode("reference", actions, seed=9, family="envelope-random", reward_error_scales=1.0,
                            **prior)
    np.testing.assert_array_equal(one, plain)
    sc = env.base_env.scenario
    dt = sc.control_period
    for k, (a, b, rk, tk) in enumerate(zip(e0, e1, r, times, strict=True)):
        np.testing.assert_array_equal(a, b)
        t_end = tk - dt * (len(b) - 1 - np.arange(len(b)))
        inside = np.ones(len(b), bool) if window == "episode" else t_end >= 0.5 - 1e-9
        want = np.sum(np.where(inside, -np.log1p(np.abs(b) / (0.01 * sc.error_scale)), 0.0)) / len(b)
        assert rk == pytest.approx(want, rel=1e-12, abs=1e-15), k
    assert np.all(r[50:] < plain[50:])  # a smaller scale: a larger cost for the same error


def test_the_rescaled_reward_refuses_the_shadow_baseline():
    with pytest.raises(ValueError, match="reward_error_scales = 0.1"):
        make_residual_env("example3", channel="reference",
                          residual_kwargs={"reward_error_scales": 0.1, "reward_baseline": "base"}, **SHORT)
    with pytest.raises(ValueError, match="reward_error_scales = 0.1"):
        ResidualSACConfig(reward_error_scales=0.1, reward_baseline="base")


def test_runs_pass_the_settings_to_their_env():
    cfg = ResidualSACConfig(reward_window="steady", reward_baseline="base", base_controller="C1-AW",
                            action_penalty=0.1, action_rate_penalty=0.05)
    env = residual_env("sac-residual-ref", "example3", cfg, SHORT)
    assert (env.reward_window, env.reward_baseline, env.action_penalty) == ("steady", "base", 0.1)
    assert env.action_rate_penalty == 0.05
    env = residual_env("sac-residual-ref", "example3", ResidualSACConfig(reward_error_scales=0.05), SHORT)
    assert env.reward_error_scales == 0.05


@pytest.mark.parametrize("name, bad", [("reward_window", "transient"), ("reward_baseline", "C2"),
                                       ("action_penalty", -0.5), ("action_penalty", 11.0),
                                       ("action_rate_penalty", -0.1), ("action_rate_penalty", 11.0),
                                       ("reward_error_scales", 0.0), ("reward_error_scales", 2.0)])
def test_bad_settings_are_refused_by_name(name, bad):
    with pytest.raises(ValueError, match=name) as info:
        make_residual_env("example3", channel="reference", residual_kwargs={name: bad}, **SHORT)
    assert info.match(repr(bad))
    with pytest.raises(ValueError, match=name):
        ResidualSACConfig(**{name: bad})


def test_pure_sac_has_no_base_to_subtract():
    with pytest.raises(ValueError, match="reward_baseline = 'base' needs a base controller"):
        make_residual_env("example3", channel="none", residual_kwargs={"reward_baseline": "base"}, **SHORT)
