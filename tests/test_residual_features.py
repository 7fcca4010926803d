"""The residual env's error-history feature (``error_mean_s``): the leaky mean of the observed
log-error, checked against an independent filter, and how runs record and refuse it."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from agents.hyperparams import ResidualSACConfig
from agents.residual import ERROR_MEAN_FIELD, EXTRA_FIELDS, make_residual_env
from agents.training import RunConfig, check_compatible, residual_env

SHORT = {"duration": 1.0, "steady_window": (0.5, 1.0)}


def test_the_feature_is_the_leaky_mean_of_the_observed_log_error():
    """Over a whole episode of random actions, the last slot equals scipy's first-order filter
    m_k = (1 - a) m_(k-1) + a f_k, a = T / tau, of the env's log_error slot, from m_0 = 0 at reset."""
    tau = 0.05
    env = make_residual_env("mismatch", channel="reference", observation="deployable",
                            residual_kwargs={"error_mean_s": tau, "base_controller": "C1-AW"}, **SHORT)
    fields = env.observation_fields
    i_err, i_mean = fields.index("log_error"), fields.index(ERROR_MEAN_FIELD)
    assert i_mean == len(fields) - 1 == env.observation_space.shape[0] - 1
    rng = np.random.default_rng(0)
    for seed in (1, 2):  # the second episode checks that reset clears the mean
        obs, _ = env.reset(seed=seed)
        assert obs[i_mean] == 0.0
        f, m = [], []
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, size=1))
            f.append(float(obs[i_err]))
            m.append(float(obs[i_mean]))
        a = env.agent_period / tau
        want = lfilter([a], [1.0, -(1.0 - a)], np.array(f))
        assert len(m) == 100
        assert np.abs(np.array(m) - want).max() < 1e-5 * max(1.0, np.abs(want).max())
        assert np.abs(want).max() > 0.1  # the error moved it: the comparison is not of zeros


def test_without_it_the_layout_is_unchanged():
    env = make_residual_env("example3", channel="reference", **SHORT)
    assert env.observation_fields[-len(EXTRA_FIELDS):] == EXTRA_FIELDS
    assert ERROR_MEAN_FIELD not in env.observation_fields
    assert env.observation_space.shape == (len(env.observation_fields),)


@pytest.mark.parametrize("name, bad, match", [
    ("error_mean_s", -0.1, r"\[0.0, 100.0\]"), ("error_mean_s", 0.005, "at least the agent period"),
    ("error_mean_s", float("nan"), "error_mean_s")])
def test_bad_settings_are_refused_by_name(name, bad, match):
    with pytest.raises(ValueError, match=name) as info:
        make_residual_env("example3", channel="reference", residual_kwargs={name: bad}, **SHORT)
    assert info.match(match)
    with pytest.raises(ValueError, match=name):
        ResidualSACConfig(**{name: -1.0})


def test_a_run_records_the_feature_and_refuses_an_env_without_it():
    cfg = ResidualSACConfig(observation="deployable", error_mean_s=1.0, base_controller="C1-AW")
    env = residual_env("sac-residual-ref", "example3", cfg, scenario_overrides=SHORT)
    run = RunConfig.of("sac-residual-ref", "example3", 10, 0, env, cfg, SHORT)
    assert run.observation_fields[-1] == ERROR_MEAN_FIELD
    assert RunConfig.from_dict(run.to_dict()).hyperparameters.error_mean_s == 1.0
    check_compatible(run, env)
    for other in (cfg.replace(error_mean_s=0.0), cfg.replace(error_mean_s=2.0)):
        with pytest.raises(ValueError, match="error_mean_s|observation_fields"):
            check_compatible(run, residual_env("sac-residual-ref", "example3", other,
                                               scenario_overrides=SHORT))
