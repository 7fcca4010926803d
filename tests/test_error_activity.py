"""The residual env's error-activity feature (``error_activity_s``) and the residual gate on it
(``residual_gate``): the feature against an independent filter, the gate's two ends bit for bit,
its middle by hand, and how runs record and refuse both."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from agents.hyperparams import SPEC_LATER, ResidualSACConfig
from agents.residual import ACTIVITY_CAP, ERROR_ACTIVITY_FIELD, ERROR_MEAN_FIELD, make_residual_env
from agents.training import RunConfig, check_compatible, residual_env

SHORT = {"duration": 1.0, "steady_window": (0.5, 1.0)}
LOOP = {"error_mean_s": 1.0, "integral_prior_gain": 6.0, "base_controller": "C1-AW", "ref_filter_hz": 5.0}
CFG = {**LOOP, "reference_filter_hz": LOOP["ref_filter_hz"]}
del CFG["ref_filter_hz"]


def _env(**residual_kwargs):
    return make_residual_env("mismatch", channel="reference", observation="deployable",
                             residual_kwargs={**LOOP, **residual_kwargs}, **SHORT)


def test_the_feature_is_the_capped_mean_of_the_fast_mean_of_the_observed_log_error():
    """h_k = (1 - b) h_(k-1) + b min(|g_k|, 1), g_k = (1 - a) g_(k-1) + a f_k (a = T / tau_f,
    b = T / tau_w), f the log_error slot, from 0 at reset: scipy's lfilter twice."""
    tau, window = 0.05, 0.3
    env = _env(error_activity_s=tau, error_activity_window_s=window)
    fields = env.observation_fields
    assert fields[-2:] == (ERROR_MEAN_FIELD, ERROR_ACTIVITY_FIELD)
    i_err, i_act = fields.index("log_error"), fields.index(ERROR_ACTIVITY_FIELD)
    rng = np.random.default_rng(0)
    for seed in (1, 2):  # the second episode checks that reset clears both means
        obs, _ = env.reset(seed=seed)
        assert obs[i_act] == 0.0 and env.error_activity == 0.0
        f, h = [], []
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, size=1))
            f.append(float(obs[i_err]))
            h.append(float(obs[i_act]))
            done = terminated or truncated
        a, b = env.agent_period / tau, env.agent_period / window
        g = lfilter([a], [1.0, -(1.0 - a)], np.array(f))
        want = lfilter([b], [1.0, -(1.0 - b)], np.minimum(np.abs(g), ACTIVITY_CAP))
        assert np.abs(np.array(h) - want).max() < 1e-5
        assert want.max() > 0.2 and np.abs(g).max() > ACTIVITY_CAP  # it moved, and the cap acted


def test_a_closed_gate_is_the_loop_and_an_open_gate_the_ungated_residual_bit_for_bit():
    """h never exceeds the cap (1), so a gate from 19 to 20 is shut: random actions give the loop
    (a = 0) in every period. A gate that opens at h = 1e-9 passes the action whole once h > 0 (from
    the second step on): the ungated env with the same actions, bit for bit."""
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, size=(100, 1)).astype(np.float32)
    actions[0] = 0.0  # at the first step h = 0 and the open gate is still shut
    shut, loop = _env(error_activity_s=0.05, residual_gate=(19.0, 20.0)), _env(error_activity_s=0.05)
    opened, plain = _env(error_activity_s=0.05, residual_gate=(0.0, 1e-9)), _env(error_activity_s=0.05)
    for env in (shut, loop, opened, plain):
        env.reset(seed=5)
    moved = False
    for a in actions:
        shut.step(a)
        loop.step(np.zeros(1, dtype=np.float32))
        assert np.array_equal(shut.last_block, loop.last_block)
        opened.step(a)
        plain.step(a)
        assert np.array_equal(opened.last_block, plain.last_block)
        moved |= not np.array_equal(plain.last_block, loop.last_block)
    assert moved  # the actions changed the plant: the comparisons are not of one trajectory


def test_between_its_ends_the_gate_scales_the_agent_s_part_by_hand():
    """action_split = (s w, loop), w = clip((h - lo) / (hi - lo), 0, 1) on the h of the
    observation; the same steps with residual_authority 0.5."""
    lo, hi = 0.05, 0.4
    env = _env(error_activity_s=0.05, residual_gate=(lo, hi), residual_authority=0.5)
    fields = env.observation_fields
    i_act, i_mean = fields.index(ERROR_ACTIVITY_FIELD), fields.index(ERROR_MEAN_FIELD)
    obs, _ = env.reset(seed=7)
    seen = set()
    for _ in range(100):
        scale, loop = env.action_split()
        w = min(max((float(obs[i_act]) - lo) / (hi - lo), 0.0), 1.0)
        assert scale == pytest.approx(0.5 * w, abs=1e-12)
        assert loop == pytest.approx(min(max(-6.0 * float(obs[i_mean]), -1.0), 1.0), abs=1e-6)
        seen.add(0 if w == 0.0 else 2 if w == 1.0 else 1)
        obs, *_ = env.step(np.array([0.5], dtype=np.float32))
    assert 1 in seen  # some steps were inside the ramp, not only at its ends


@pytest.mark.parametrize("kwargs, match", [
    ({"error_activity_s": -0.1}, r"error_activity_s.*\[0.0, 100.0\]"),
    ({"error_activity_s": 0.005}, "error_activity_s.*at least the agent period"),
    ({"error_activity_s": 0.05, "error_activity_window_s": 0.0}, "error_activity_window_s"),
    ({"residual_gate": (0.1, 0.2)}, "residual_gate.*error_activity_s > 0"),
    ({"error_activity_s": 0.05, "residual_gate": (0.2, 0.1)}, r"residual_gate.*h_lo < h_hi"),
    ({"error_activity_s": 0.05, "residual_gate": (0.1, 30.0)}, r"residual_gate\[1\]"),
    ({"error_activity_s": 0.05, "residual_gate": (0.1,)}, "residual_gate"),
    ({"error_activity_s": 0.05, "residual_gate": "on"}, "residual_gate")])
def test_bad_settings_are_refused_in_one_line_by_name(kwargs, match):
    with pytest.raises(ValueError, match=match) as info:
        _env(**kwargs)
    assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match=match.split(".")[0].split("\\")[0]):
        ResidualSACConfig(**CFG, **kwargs)


def test_a_run_records_both_and_refuses_an_env_that_differs():
    cfg = ResidualSACConfig(observation="deployable", **CFG, error_activity_s=0.05,
                            error_activity_window_s=0.5, residual_gate=(0.1, 0.16))
    env = residual_env("sac-residual-ref", "example3", cfg, scenario_overrides=SHORT)
    assert env.residual_gate == (0.1, 0.16) and env.error_activity_window_s == 0.5
    run = RunConfig.of("sac-residual-ref", "example3", 10, 0, env, cfg, SHORT)
    assert run.observation_fields[-1] == ERROR_ACTIVITY_FIELD
    back = RunConfig.from_dict(run.to_dict()).hyperparameters
    assert (back.error_activity_s, back.error_activity_window_s) == (0.05, 0.5)
    assert back.residual_gate == (0.1, 0.16)
    check_compatible(run, env)
    for other in (cfg.replace(residual_gate=None), cfg.replace(residual_gate=(0.1, 0.2)),
                  cfg.replace(error_activity_window_s=1.0)):
        with pytest.raises(ValueError, match="error_activity"):
            check_compatible(run, residual_env("sac-residual-ref", "example3", other,
                                               scenario_overrides=SHORT))
    # the defaults are the fields' values before they existed: earlier runs keep their identity
    names = ("error_activity_s", "error_activity_window_s", "residual_gate")
    assert {k: SPEC_LATER[k] for k in names} == {
        "error_activity_s": ResidualSACConfig().error_activity_s,
        "error_activity_window_s": ResidualSACConfig().error_activity_window_s,
        "residual_gate": ResidualSACConfig().residual_gate}
