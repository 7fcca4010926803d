"""The scripted integral loop (agents.integral_action) and its experiment."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.evaluation import evaluate_policy
from agents.hyperparams import ResidualSACConfig
from agents.integral_action import IntegralLoop
from agents.residual import ERROR_MEAN_FIELD, make_residual_env
from experiments import integral_loop

KW = {"base_controller": "C1-AW", "error_mean_s": 1.0, "ref_filter_hz": 5.0}


def test_the_action_is_minus_the_gain_times_the_feature_clipped():
    env = make_residual_env("example3", channel="reference", observation="deployable", residual_kwargs=KW)
    act = IntegralLoop(4.0).policy(env)
    slot = env.observation_fields.index(ERROR_MEAN_FIELD)
    obs = np.zeros(env.observation_space.shape, dtype=np.float32)
    for m, want in ((0.1, -0.4), (-0.05, 0.2), (0.3, -1.0), (-2.0, 1.0), (0.0, 0.0)):
        obs[slot] = m
        assert act(obs)[0] == pytest.approx(want, abs=1e-7)
    obs[:slot] = 5.0  # only the feature counts
    obs[slot] = 0.1
    assert act(obs)[0] == pytest.approx(-0.4, abs=1e-7)


def test_it_is_refused_without_the_feature_and_with_a_bad_gain():
    env = make_residual_env("example3", channel="reference")
    with pytest.raises(ValueError, match="error_mean"):
        IntegralLoop(1.0).policy(env)
    with pytest.raises(ValueError, match="gain"):
        IntegralLoop(-1.0)


def test_the_loop_shrinks_the_systematic_error_of_c1_aw_on_a_mismatched_plant():
    """The sanity check of a control law: on mismatch (flow gain, friction and disturbances off
    the nominal model) the loop's Az is well below C1-AW's on every seed, and a gain of 0 gives
    C1-AW bit for bit."""
    env = make_residual_env("mismatch", channel="reference", observation="deployable", residual_kwargs=KW)
    seeds = [10_000, 10_001]
    base = evaluate_policy(env, None, seeds)
    loop = evaluate_policy(env, IntegralLoop(6.0).policy(env), seeds)
    off = evaluate_policy(env, IntegralLoop(0.0).policy(env), seeds)
    assert all(lp["Az"] < 0.6 * b["Az"] for b, lp in zip(base, loop))
    assert not any(lp["violated"] for lp in loop)
    assert [o["Az"] for o in off] == [b["Az"] for b in base]


@pytest.mark.costly(4)
def test_the_experiment_writes_its_summary_on_a_small_budget(tmp_path):
    s = integral_loop.main(["--out", str(tmp_path), "--gains", "0", "5", "--tune-draws", "3",
                            "--fixed-seeds", "1", "--suite-limit", "2"])
    assert s == json.loads((tmp_path / "summary.json").read_text())
    assert (tmp_path / "summary.md").read_text().startswith("# C1-AW + integral loop")
    t = s["tuning"]
    assert s["gain"] == t["best_gain"] == min((float(g) for g in t["gains"]),
                                              key=lambda g: t["gains"][repr(g)]["median_Az"])
    assert t["gains"]["0.0"]["median_Az"] == t["base_median_Az"]  # gain 0 is C1-AW
    for suite in integral_loop.SUITES:
        agg = s["suites"][suite]["aggregate"]
        rows = s["suites"][suite]["conditions"]
        assert len(rows) == 2
        wins = np.mean([r["Az"][integral_loop.NAME] < r["Az"]["C1-AW"] for r in rows])
        assert agg[integral_loop.NAME]["win_rate"] == wins
    with pytest.raises(SystemExit):
        integral_loop.main(["--out", str(tmp_path), "--tune-draws", "0"])


def test_as_a_prior_the_loop_is_what_a_zero_action_gives_bit_for_bit():
    """ResidualEnv(integral_prior_gain=k) at a = 0 is the loop on the plain env, error and command
    in every period; a nonzero action moves it, and the prior needs the feature."""
    kw = {"duration": 2.0, "steady_window": (1.0, 2.0)}
    prior = make_residual_env("mismatch", channel="reference", observation="deployable",
                              residual_kwargs={**KW, "integral_prior_gain": 6.0}, **kw)
    plain = make_residual_env("mismatch", channel="reference", observation="deployable",
                              residual_kwargs=KW, **kw)
    act = IntegralLoop(6.0).policy(plain)
    obs_p, _ = prior.reset(seed=3)
    obs, _ = plain.reset(seed=3)
    moved = False
    for _ in range(150):  # of the episode's 200 agent steps
        obs_p, *_ = prior.step(np.zeros(1, dtype=np.float32))
        obs, *_ = plain.step(act(obs))
        assert np.array_equal(prior.last_block, plain.last_block)
        moved |= abs(float(act(obs)[0])) > 0.05
    assert moved  # the loop acted, so the comparison is not of zeros
    prior.step(np.ones(1, dtype=np.float32))  # the agent's action adds to the loop's
    plain.step(act(obs))
    assert not np.array_equal(prior.last_block[:, 1], plain.last_block[:, 1])
    with pytest.raises(ValueError, match="error_mean_s"):
        make_residual_env("example3", channel="reference", residual_kwargs={"integral_prior_gain": 1.0})


def test_the_residual_authority_scales_the_agent_s_part_only():
    """With residual_authority = s the action applied is clip(s a + loop): an agent's a on it gives
    the same periods, bit for bit, as the action s a at authority 1 (dyadic values, so s a is exact in
    float32); a = 0 is still the loop. Bad values and an authority without a prior are refused."""
    kw = {"duration": 1.0, "steady_window": (0.5, 1.0)}
    prior = {**KW, "integral_prior_gain": 6.0}
    half = make_residual_env("mismatch", channel="reference", observation="deployable",
                             residual_kwargs={**prior, "residual_authority": 0.5}, **kw)
    full = make_residual_env("mismatch", channel="reference", observation="deployable",
                             residual_kwargs=prior, **kw)
    half.reset(seed=4)
    full.reset(seed=4)
    actions = [1.0, -1.0, 0.5, -0.75, 0.0, 0.25] * 10
    for a in actions:
        half.step(np.array([a], dtype=np.float32))
        full.step(np.array([0.5 * a], dtype=np.float32))
        assert np.array_equal(half.last_block, full.last_block)
    for bad in (0.0, 1.5, -0.5):
        with pytest.raises(ValueError, match="residual_authority"):
            make_residual_env("example3", channel="reference",
                              residual_kwargs={**prior, "residual_authority": bad})
    with pytest.raises(ValueError, match="integral_prior_gain"):
        make_residual_env("example3", channel="reference", residual_kwargs={**KW, "residual_authority": 0.5})
    with pytest.raises(ValueError, match="residual_authority"):
        ResidualSACConfig(residual_authority=0.5)  # no prior
    with pytest.raises(ValueError, match="residual_authority"):
        ResidualSACConfig(error_mean_s=1.0, integral_prior_gain=6.0, residual_authority=2.0)


def test_compare_conditions_against_the_committed_loop_by_hand():
    """experiments.studies.compare_conditions on the committed error-history run: seed 0's figures from the
    two summaries by hand; a group the summary lacks is refused by name."""
    from pathlib import Path

    from experiments.studies.compare_conditions import compare

    root = Path(__file__).resolve().parents[1] / "results"
    group = "SAC-residual-ref-error-mean"
    r = compare(root / "generalization-error-mean", group, root / "integral-loop", "envelope-v0")
    rows = json.loads((root / "generalization-error-mean" / "summary.json").read_text())["suites"][
        "envelope-v0"]["conditions"]
    loop = {c["condition"]: c["Az"][integral_loop.NAME] for c in json.loads(
        (root / "integral-loop" / "summary.json").read_text())["suites"]["envelope-v0"]["conditions"]}
    az0 = np.array([row["Az"][group][0] for row in rows])
    ref = np.array([loop[row["id"]] for row in rows])
    assert r["seeds"] == 5 and r["conditions"] == 64
    assert r["per_seed"]["win_rate_vs_loop"][0] == np.mean(az0 < ref)
    assert r["per_seed"]["median_vs_loop"][0] == pytest.approx(np.median(az0) / np.median(ref) - 1, rel=1e-12)
    with pytest.raises(ValueError, match="'nope'"):
        compare(root / "generalization-error-mean", "nope", root / "integral-loop", "envelope-v0")


def test_compare_conditions_refuses_a_folder_as_its_output(tmp_path, capsys):
    from experiments.studies.compare_conditions import main

    with pytest.raises(SystemExit) as info:
        main(["--learned", "results/generalization-error-mean", "--group", "g", "--out", str(tmp_path)])
    assert info.value.code == 2
    assert "argument --out: " in (err := capsys.readouterr().err) and "is an existing directory" in err


def test_training_return_of_a_run_by_hand(tmp_path):
    """experiments.studies.training_return on one draw, for a run with the error-history feature and no loop
    prior (a short one trained here, as the study's runs were set up): the zero action's mean
    reward per step is the mean over every control period of -log(1 + |e| / e_s), from the error
    trace of the same episode run through agents.evaluation; the loop's Az is IntegralLoop's on the
    same env and seed."""
    from agents.evaluation import RunEvaluator, evaluate_residual
    from agents.sac import agent_config
    from agents.training import train
    from experiments.studies.training_return import DRAW_SEED0, run_returns
    from hydro_env.families import get_family
    from hydro_env.family import scenario_from_draw

    run_dir = tmp_path / "run"
    cfg = agent_config("sac-residual-ref", overrides={"observation": "deployable", "base_controller": "C1-AW",
                                                      "error_mean_s": 1.0, "learning_starts": 50,
                                                      "actor_delay": 50})
    train("sac-residual-ref", None, 120, 0, run_dir, checkpoint_every=0, progress_bar=False, config=cfg,
          family="envelope-random")
    r = run_returns(run_dir, draws=1, gain=6.0)
    assert sorted(r["policies"]) == ["agent", "loop", "zero"] and r["loop_policy"] == "loop"
    run = RunEvaluator(run_dir)
    sc = scenario_from_draw(get_family("envelope-random").draw(np.random.default_rng(DRAW_SEED0)))
    env = run.env(sc)
    (zero,), trace = evaluate_residual(env, None, [DRAW_SEED0])
    want = np.mean(-np.log1p(np.abs(trace["e"]) / sc.error_scale))
    assert r["policies"]["zero"]["mean_reward"] == pytest.approx(want, rel=1e-9)
    assert r["policies"]["zero"]["Az"] == [zero["Az"]]
    (loop,), _ = evaluate_residual(env, integral_loop.IntegralLoop(6.0).policy(env), [DRAW_SEED0])
    assert r["policies"]["loop"]["Az"] == [loop["Az"]]
    assert loop["Az"] < zero["Az"]
