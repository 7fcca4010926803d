"""Training on families and evaluating anywhere: the deployable observation, family mixtures, the base
controller rebuilt per draw, run configurations of family runs, evaluate_run, and a tiny
generalisation benchmark with its resume."""

from __future__ import annotations

import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import hydro_env  # noqa: F401  (registers HydroServo-v0)
from agents.controller import make_controller
from agents.residual import ResidualEnv
from hydro_env.families import FAMILIES, MIXTURES, get_family
from hydro_env.family import FamilyMixture
from hydro_env.measurement import M_DDYD, M_DYD, M_T
from hydro_env.observation import DEPLOYABLE_REFERENCE_SCALES, OBS_FIELDS, OBSERVATION_LAYOUTS, TIME_FIELDS

ROOT = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------------- the observation
def test_deployable_layout_drops_time_and_phase_and_fixes_the_reference_scales() -> None:
    full = gym.make("HydroServo-v0", family="envelope-random")
    dep = gym.make("HydroServo-v0", family="envelope-random", observation="deployable")
    assert dep.observation_space.shape == (len(OBS_FIELDS) - len(TIME_FIELDS),)
    assert dep.unwrapped.observation_fields == OBSERVATION_LAYOUTS["deployable"]
    assert not set(TIME_FIELDS) & set(dep.unwrapped.observation_fields)
    amp, w = DEPLOYABLE_REFERENCE_SCALES
    i_dyd = dep.unwrapped.observation_fields.index("dyd")
    i_ddyd = dep.unwrapped.observation_fields.index("ddyd")
    for seed in range(4):  # other draws, other references: the same physical scale
        o_full, _ = full.reset(seed=seed)
        o_dep, _ = dep.reset(seed=seed)
        for _ in range(300):
            o_full, *_ = full.step(np.zeros(1))
            o_dep, *_ = dep.step(np.zeros(1))
        m = dep.unwrapped.measurement
        assert o_dep[i_dyd] == pytest.approx(m[M_DYD] / (amp * w), rel=1e-6)
        assert o_dep[i_ddyd] == pytest.approx(m[M_DDYD] / (amp * w * w), rel=1e-6)
        # the slots that do not involve the reference's scales are the full layout's
        for j, name in enumerate(dep.unwrapped.observation_fields):
            if name in ("y", "yd", "margin_low", "margin_high", "p1", "p2", "log_error", "prev_action"):
                assert o_dep[j] == o_full[OBS_FIELDS.index(name)], name
    # the time is nowhere in it: the same state at two times gives the same observation
    assert m[M_T] > 0.0


def test_unknown_layout_is_refused() -> None:
    with pytest.raises(ValueError, match="observation.*'phase_free'.*accepted"):
        gym.make("HydroServo-v0", observation="phase_free")


# ----------------------------------------------------------------------------- mixtures
def test_mixture_draws_each_member_by_seed() -> None:
    mix = get_family("envelope-random")
    assert isinstance(mix, FamilyMixture)
    names = [mix.draw(np.random.default_rng(s))["family"] for s in range(40)]
    assert set(names) == {"example3-random", "mismatch-random"}
    assert mix.draw(np.random.default_rng(7)) == mix.draw(np.random.default_rng(7))
    assert set(MIXTURES) & set(FAMILIES) == set()
    with pytest.raises(ValueError, match="members"):
        FamilyMixture("empty", ())


def test_residual_env_rebuilds_its_base_for_every_draw() -> None:
    """a = 0 on a family env is the base controller of each draw's own scenario, period by period
    (to rounding: the policy's action u / u_max times u_max is u to one ulp)."""
    renv = ResidualEnv(gym.make("HydroServo-v0", family="envelope-random", observation="deployable"),
                       channel="reference", base_controller="C1-AW")
    ref = gym.make("HydroServo-v0", family="envelope-random", observation="deployable")
    for seed in (1, 2, 3):
        renv.reset(seed=seed)
        ref.reset(seed=seed)
        assert renv.base_env.scenario == ref.unwrapped.scenario
        ctrl = make_controller("C1-AW", ref.unwrapped.scenario)
        for _ in range(30):
            renv.step(np.zeros(1, dtype=np.float32))
            for j in range(renv.hold):
                u = ctrl(ref.unwrapped.sim.meas)
                ref.step(np.array([u / ref.unwrapped.core.u_max]))
                assert renv.last_block[j, 1] == pytest.approx(np.clip(u, -10.0, 10.0), rel=1e-12, abs=1e-15)
            np.testing.assert_allclose(renv.base_env.true_state, ref.unwrapped.true_state, rtol=1e-9)


# ----------------------------------------------------------------------------- runs on families
@pytest.fixture(scope="module")
def family_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from agents.sac import agent_config
    from agents.training import train

    out = tmp_path_factory.mktemp("family_run")
    cfg = agent_config("sac-residual-ref", overrides={"observation": "deployable", "base_controller": "C1-AW",
                                                      "learning_starts": 50, "actor_delay": 50})
    train("sac-residual-ref", None, 120, 0, out, checkpoint_every=0, progress_bar=False, config=cfg,
          family="envelope-random")
    return out


def test_family_run_records_family_layout_and_base(family_run: Path) -> None:
    from agents.training import RunConfig, check_compatible, load_run, make_training_env

    cfg = RunConfig.read(family_run / "config.json")
    assert cfg.family == "envelope-random" and cfg.scenario == "example3"
    assert cfg.observation_fields[:11] == OBSERVATION_LAYOUTS["deployable"]
    assert cfg.hyperparameters.base_controller == "C1-AW"
    model, _ = load_run(family_run)  # rebuilt on its family
    assert model.observation_space.shape == (15,)
    # another layout, base or family is refused, naming what differs
    full = make_training_env("sac-residual-ref", "example3", cfg.hyperparameters.replace(observation="full"),
                             family="envelope-random")
    with pytest.raises(ValueError, match="observation_fields"):
        check_compatible(cfg, full)
    other_base = make_training_env("sac-residual-ref", "example3",
                                   cfg.hyperparameters.replace(base_controller="C1"),
                                   family="envelope-random")
    with pytest.raises(ValueError, match="base_controller"):
        check_compatible(cfg, other_base)
    other_family = make_training_env("sac-residual-ref", "example3", cfg.hyperparameters,
                                     family="envelope-ood")
    with pytest.raises(ValueError, match="scenario = 'envelope-random'"):
        check_compatible(cfg, other_family)


def test_runs_of_earlier_versions_keep_their_identity() -> None:
    """Fields added since (family, curriculum, observation, base_controller, algo) leave earlier runs'
    hashes alone:
    at their defaults the identity is the hash of the record as earlier versions wrote it."""
    import dataclasses
    import hashlib

    from agents.hyperparams import LATER_FIELDS
    from agents.sac import agent_config
    from agents.training import RunConfig, make_training_env, resolve_config

    env = make_training_env("sac-residual", "example3")
    hp = resolve_config(agent_config("sac-residual"), env)
    cfg = RunConfig.of("sac-residual", "example3", 1000, 3, env, hp)
    old = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)
           if f.name not in ("timesteps", "family", "curriculum")}
    old["hyperparameters"] = {k: v for k, v in hp.to_dict().items() if k not in LATER_FIELDS}
    # earlier versions named the agent's own previous action "prev_action" too (issue 29, item 11)
    old["observation_fields"] = ["prev_action" if f == "prev_agent_action" else f
                                 for f in old["observation_fields"]]
    old["observation_shape"] = list(old["observation_shape"])
    text = json.dumps(old, sort_keys=True, allow_nan=False)
    assert cfg.identity() == hashlib.sha256(text.encode()).hexdigest()
    # and a run on a family or with another base hashes differently
    assert RunConfig.of("sac-residual", "example3", 1000, 3, env, hp, family="envelope-random").identity() \
        != cfg.identity()
    assert RunConfig.of("sac-residual", "example3", 1000, 3, env,
                        hp.replace(base_controller="C1-AW")).identity() != cfg.identity()
    assert RunConfig.of("sac-residual", "example3", 1000, 3, env, hp.replace(algo="sbx")).identity() \
        != cfg.identity()
    from hydro_env.curriculum import WideningCurriculum

    assert RunConfig.of("sac-residual", "example3", 1000, 3, env, hp, family="envelope-random",
                        curriculum=WideningCurriculum()).identity() != RunConfig.of(
        "sac-residual", "example3", 1000, 3, env, hp, family="envelope-random").identity()
    # committed runs of the format before identities still load
    root = Path(__file__).resolve().parents[1] / "results" / "benchmark" / "runs"
    for p in sorted(root.glob("*/*/seed0/config.json")):
        assert RunConfig.read(p).family is None


@pytest.mark.parametrize("results", sorted(p.name for p in (ROOT / "results").glob("generalization*")
                                             if (p / "generalization_spec.json").is_file()))
def test_committed_benchmarks_still_match_their_configuration(results: str) -> None:
    """--resume and --summarize compare the committed spec with the configuration file's: fields
    added to the agents' settings since (SPEC_LATER) must leave it alone at their defaults."""
    from experiments.generalization import SPEC_FILE, GeneralizationConfig

    out = ROOT / "results" / results
    config = ROOT / "experiments" / "configs" / f"{results}.json"  # results/NAME was run from NAME.json
    spec = json.loads((out / SPEC_FILE).read_text())
    assert json.loads(json.dumps(GeneralizationConfig.read(config).spec())) == spec
    # the summary records the file it was run from by its path then (experiments/NAME.json before the
    # configurations moved to experiments/configs/): its name, not its folder, must match
    assert Path(json.loads((out / "summary.json").read_text())["meta"]["config"]).name == config.name


def test_evaluate_run_serves_any_scenario_of_the_same_scales(family_run: Path) -> None:
    from agents.evaluation import evaluate_run
    from hydro_env.scenarios import make_scenario
    from hydro_env.suites import load

    sc = load("envelope-v0")[40].with_overrides(duration=1.0, steady_window=(0.5, 1.0))
    a = evaluate_run(family_run, sc, [5, 6])
    b = evaluate_run(family_run, sc, [5])
    assert len(a) == 2 and a[0]["Az"] == b[0]["Az"] and math.isfinite(a[1]["Az"])
    assert {"Az", "Mz", "violated", "ended_early"} <= set(a[0])
    with pytest.raises(ValueError, match="error_scale = 0.001 m differs from the run's 0.0001 m"):
        evaluate_run(family_run, "example1", [0])
    with pytest.raises(ValueError, match="control period 0.003 s does not divide"):
        evaluate_run(family_run, make_scenario("example3", control_period=0.003, substep=0.001,
                                               duration=1.0, steady_window=(0.5, 1.0)), [0])


# ----------------------------------------------------------------------------- the benchmark
TINY = {"family": "envelope-random", "base": "C1-AW", "timesteps": 150, "checkpoint_every": 100,
        "learned": [{"name": "SAC-residual-ref", "agent": "sac-residual-ref", "seeds": 1,
                     "select": {"draws": 1, "from_step": 0}}],
        "hyperparameters": {"sac-residual-ref": {"learning_starts": 50, "actor_delay": 50}},
        "scripted": ["C1-AW", "PID"], "suites": ["envelope-v0"], "suite_limit": 2,
        "fixed_trajectory": {"scenarios": ["example3"], "eval_seeds": 1,
                             "scenario_overrides": {"duration": 1.5, "steady_window": [0.5, 1.5]},
                             "ilc_iterations": [1]},
        "workers": 1}


@pytest.fixture(scope="module")
def tiny_benchmark(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict]:
    from experiments.generalization import main

    d = tmp_path_factory.mktemp("generalization")
    cfg = d / "config.json"
    cfg.write_text(json.dumps(TINY))
    out = d / "out"
    return cfg, out, main(["--out", str(out), "--config", str(cfg)])


def test_tiny_benchmark_writes_the_summary_schema(tiny_benchmark: tuple[Path, Path, dict]) -> None:
    _, out, summary = tiny_benchmark
    assert summary == json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["base"] == "C1-AW"
    assert summary["best_residual"] == "SAC-residual-ref"
    assert summary["runs"] == {"SAC-residual-ref": ["runs/SAC-residual-ref/seed0"]}
    agg = summary["suites"]["envelope-v0"]["aggregate"]
    for name in ("C1-AW", "PID", "SAC-residual-ref"):
        keys = {"median_Az", "iqm_Az", "cvar10_Az", "failure_rate", "violation_rate", "win_rate"}
        assert keys <= set(agg[name])
    # the win rate is the share of conditions beaten, from the per-condition figures
    rows = summary["suites"]["envelope-v0"]["conditions"]
    wins = np.mean([r["Az"]["PID"] < r["Az"]["C1-AW"] for r in rows])
    assert agg["PID"]["win_rate"] == wins
    assert "ILC" in summary["fixed_trajectory"]["example3"]
    for f in ("summary.md", "az_cdf_envelope-v0.png", "learning_curves.png", "fixed_trajectory.png",
              "runs/SAC-residual-ref/seed0/model.zip", "runs/SAC-residual-ref/seed0/monitor.csv"):
        assert (out / f).is_file(), f
    assert not (out / "runs/SAC-residual-ref/seed0/checkpoints").exists()
    # the group chose its checkpoint: the suites judged the selected model, the snapshots are gone
    run = out / "runs/SAC-residual-ref/seed0"
    record = json.loads((run / "selection.json").read_text())
    assert sorted(record["candidates"], key=int) == ["100", "150"]
    assert summary["selected_steps"] == {"SAC-residual-ref": {"0": record["chosen_step"]}}
    assert (run / "selected_model.zip").is_file() and not (run / "snapshots").exists()


def test_selection_effect_replays_the_last_model_beside_the_selected_one(
        tiny_benchmark: tuple[Path, Path, dict]) -> None:
    from agents.evaluation import evaluate_run
    from experiments.studies.selection_effect import main
    from hydro_env.suites import load

    _, out, summary = tiny_benchmark
    (r,) = main(["--benchmark", str(out)])["groups"]["SAC-residual-ref"]["per_seed"]
    rows = summary["suites"]["envelope-v0"]["conditions"]
    last = [evaluate_run(out / r["run"], sc, [c["seed"]], model_file="model.zip")[0]["Az"]
            for sc, c in zip(load("envelope-v0"), rows)]
    assert r["suites"]["envelope-v0"]["last_Az"] == last
    selected = np.array([c["Az"]["SAC-residual-ref"][0] for c in rows])
    base = np.array([c["Az"]["C1-AW"] for c in rows])
    assert r["suites"]["envelope-v0"]["selected"]["win_rate"] == np.mean(selected < base)
    assert r["suites"]["envelope-v0"]["last"]["median_vs_base"] == pytest.approx(
        np.median(last) / np.median(base) - 1.0, rel=1e-12)


@pytest.mark.costly(6)
def test_tiny_benchmark_resumes_only_missing_jobs(tiny_benchmark: tuple[Path, Path, dict],
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    from agents.evaluation import evaluate_run
    from experiments.generalization import main
    from hydro_env.suites import load, load_data

    cfg, out, summary = tiny_benchmark
    kept = out / "scripted" / "PID.json"
    mtime = kept.stat().st_mtime_ns
    (out / "scripted" / "C1-AW.json").unlink()
    again = main(["--out", str(out), "--config", str(cfg), "--resume"])
    assert kept.stat().st_mtime_ns == mtime               # a finished job is not run again
    assert again["suites"]["envelope-v0"]["aggregate"] == summary["suites"]["envelope-v0"]["aggregate"]
    # a committed run reproduces its per-condition Az through evaluate_run
    run = out / again["runs"]["SAC-residual-ref"][0]
    cond = load_data("envelope-v0")["conditions"][1]
    (m,) = evaluate_run(run, load("envelope-v0")[1], [cond["seed"]])
    assert m["Az"] == again["suites"]["envelope-v0"]["conditions"][1]["Az"]["SAC-residual-ref"][0]
    # another design in the same folder is refused; so is a fresh run over results
    other = cfg.with_name("other.json")
    other.write_text(json.dumps({**TINY, "timesteps": 151}))
    with pytest.raises(SystemExit):
        main(["--out", str(out), "--config", str(other), "--resume"])
    with pytest.raises(SystemExit):
        main(["--out", str(out), "--config", str(cfg)])
    assert "--overwrite" in capsys.readouterr().err


def test_seeds_grow_only_where_nothing_else_changes() -> None:
    from experiments.generalization import GeneralizationConfig, seeds_grow

    def spec(**change: object) -> dict:
        return json.loads(json.dumps(GeneralizationConfig.from_dict({**TINY, **change}).spec()))

    def learned(seeds: int, **more: object) -> list[dict]:
        return [{**TINY["learned"][0], "seeds": seeds, **more}]

    assert seeds_grow(spec(), spec(learned=learned(3)))
    assert not seeds_grow(spec(), spec())                                   # nothing grows
    assert not seeds_grow(spec(learned=learned(3)), spec())                 # fewer seeds
    assert not seeds_grow(spec(), spec(learned=learned(3), timesteps=151))  # and another budget
    assert not seeds_grow(spec(), spec(learned=learned(3, name="other")))   # and another group


@pytest.mark.costly(5)
def test_a_resume_may_add_seeds_and_keeps_the_finished_runs(tiny_benchmark: tuple[Path, Path, dict],
                                                            tmp_path: Path) -> None:
    """A configuration whose only change is more seeds resumes the benchmark: the finished runs are
    kept as they are, the new seeds run, and the folder then belongs to the grown benchmark."""
    import shutil

    from experiments.generalization import SPEC_FILE, GeneralizationConfig, main

    cfg, out, summary = tiny_benchmark
    grown_out = tmp_path / "out"
    shutil.copytree(out, grown_out)  # the shared benchmark stays as the other tests read it
    first = grown_out / "runs" / "SAC-residual-ref" / "seed0" / "job_result.json"
    mtime = first.stat().st_mtime_ns
    grown = tmp_path / "grown.json"
    grown.write_text(json.dumps({**TINY, "learned": [{**TINY["learned"][0], "seeds": 2}]}))
    again = main(["--out", str(grown_out), "--config", str(grown), "--resume"])
    assert first.stat().st_mtime_ns == mtime
    assert again["runs"]["SAC-residual-ref"] == ["runs/SAC-residual-ref/seed0", "runs/SAC-residual-ref/seed1"]
    assert again["complete"]
    rows = again["suites"]["envelope-v0"]["conditions"]
    assert [r["Az"]["SAC-residual-ref"][0] for r in rows] == [
        r["Az"]["SAC-residual-ref"][0] for r in summary["suites"]["envelope-v0"]["conditions"]]
    assert json.loads((grown_out / SPEC_FILE).read_text()) == json.loads(
        json.dumps(GeneralizationConfig.read(grown).spec()))
    # now the grown benchmark's folder: it resumes with that configuration, not with the first
    main(["--out", str(grown_out), "--config", str(grown), "--resume"])
    with pytest.raises(SystemExit):
        main(["--out", str(grown_out), "--config", str(cfg), "--resume"])


@pytest.mark.parametrize(("change", "match"), [
    ({"base": "C2"}, "base"),
    ({"timesteps": 0}, "timesteps"),
    ({"scripted": ["PID"]}, "must include the base"),
    ({"suites": ["nope"]}, "suite"),
    ({"learned": [{"name": "x", "agent": "sac", "seeds": 0}]}, "seeds = 0"),
    ({"learned": [{"name": "x", "agent": "sac", "seeds": 1, "select": {"draws": 0}}]}, "draws = 0"),
    ({"learned": [{"name": "x", "agent": "sac", "seeds": 1, "select": {"draw": 5}}]},
     r"unknown entries \['draw'\]"),
    ({"hyperparameters": {"sac": {"gamma": 2.0}}}, "gamma"),
    ({"extra": 1}, "unknown entries"),
])
def test_bad_configuration_is_refused(change: dict, match: str) -> None:
    from experiments.generalization import GeneralizationConfig

    with pytest.raises(ValueError, match=match):
        GeneralizationConfig.from_dict({**TINY, **change})


@pytest.mark.parametrize("results", ["generalization", "generalization-30k"])
def test_evaluate_run_reproduces_a_committed_condition(results: str) -> None:
    """The committed benchmark's best residual, seed 0, on one envelope-v0 condition: evaluate_run
    gives the committed Az (the issue's check that the results are the models'). The main
    benchmark's is an SBX model on the integral loop with the error-history feature, rebuilt from
    what its config records, whose run chose its checkpoint (evaluate_run loads the selected model,
    or its slim policy where the full one is not kept: tests/test_policy_file.py); the 30,000-step
    one a torch model."""
    from agents.evaluation import evaluate_run
    from hydro_env.suites import load

    if results != "generalization-30k":
        pytest.importorskip("sbx", reason="an SBX run: pip install -e '.[jax]'")
    root = Path(__file__).resolve().parents[1] / "results" / results
    summary = json.loads((root / "summary.json").read_text())
    name = summary["best_residual"]
    run = root / summary["runs"][name][0]
    i = 40  # a mismatch-random condition: friction, valve lag and disturbances drawn
    row = summary["suites"]["envelope-v0"]["conditions"][i]
    assert row["family"] == "mismatch-random"
    (m,) = evaluate_run(run, load("envelope-v0")[i], [row["seed"]])
    # one machine gives it bit for bit. On another CPU torch's kernels round the policy's matrix
    # products differently, and the closed loop carries the last bits into Az: the 30,000-step
    # (torch) model, recorded on an Intel Xeon, gives 5.487e-5 against 5.535e-5 m on an AMD EPYC
    # (0.9 %). The SBX models (JAX) reproduce to 1e-9 on both.
    assert m["Az"] == pytest.approx(row["Az"][name][0], rel=1e-9 if results != "generalization-30k" else 0.02)
    assert int(m["violated"]) <= row["violated"][name]
    effect = root / "selection_effect.json"
    # the run's last model is another one, replayed by experiments.studies.selection_effect
    if effect.is_file():
        (seed0, *_) = json.loads(effect.read_text())["groups"][name]["per_seed"]
        (last,) = evaluate_run(run, load("envelope-v0")[i], [row["seed"]], model_file="model.zip")
        assert last["Az"] == pytest.approx(seed0["suites"]["envelope-v0"]["last_Az"][i], rel=1e-9)
        assert last["Az"] != m["Az"]


def test_policy_slope_of_a_committed_run_matches_a_finite_difference_by_hand() -> None:
    """experiments.studies.policy_slope on the main benchmark's best residual (the error-history feature
    on the loop), seed 0, one condition: the slope it reports is the median of the policy's finite
    differences in the field, recomputed here at the first sampled step; an unknown field is
    refused by name."""
    pytest.importorskip("sbx", reason="an SBX run: pip install -e '.[jax]'")
    from agents.evaluation import RunEvaluator
    from experiments.studies.policy_slope import policy_slope
    from hydro_env.suites import load, load_data

    run_dir = (Path(__file__).resolve().parents[1] / "results" / "generalization" / "runs"
               / "SAC-residual-ref-on-loop" / "seed0")
    r = policy_slope(run_dir, "error_mean", conditions=1, skip_steps=990)
    assert r["samples"] == 1  # steps 990 of a 1000-step episode
    run = RunEvaluator(run_dir)
    env = run.env(load("envelope-v0")[0])
    obs, _ = env.reset(seed=int(load_data("envelope-v0")["conditions"][0]["seed"]))
    for _ in range(990):
        obs, *_ = env.step(run.act(obs))
    moved = obs.copy()
    moved[env.observation_fields.index("error_mean")] += 0.05
    assert r["slope_median"] == pytest.approx(float((run.act(moved) - run.act(obs))[0]) / 0.05, rel=1e-6)
    with pytest.raises(ValueError, match="'time'"):
        policy_slope(run_dir, "time", conditions=1)
