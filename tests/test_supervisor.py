"""The safety supervisor (agents.supervisor): safe actions pass bit for bit, unsafe ones are replaced,
never a non-finite action, bad settings refused, and the adversaries held inside where C1-AW holds."""

from __future__ import annotations

import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import hydro_env  # noqa: F401  (registers HydroServo-v0)
from agents.adversaries import ADVERSARIES, adversary_env, make_adversary
from agents.evaluation import evaluate_policy
from agents.residual import ResidualEnv
from agents.supervisor import STAT_KEYS, SupervisedEnv, Supervisor, SupervisorConfig, supervisor_config
from hydro_env.measurement import M_Y
from hydro_env.suites import load, load_data

ROOT = Path(__file__).resolve().parents[1]


def _play(env: gym.Env, actions: list[float], seed: int
          ) -> tuple[list[np.ndarray], list[np.ndarray], list[dict]]:
    obs, _ = env.reset(seed=seed)
    blocks, observations, infos = [], [obs], []
    for a in actions:
        obs, _, terminated, truncated, info = env.step(np.array([a], dtype=np.float32))
        blocks.append(env.last_block.copy())
        observations.append(obs)
        infos.append(info)
        if terminated or truncated:
            break
    return blocks, observations, infos


@pytest.mark.parametrize("channel", ["reference", "voltage", "none"])
def test_safe_actions_pass_bit_for_bit(channel: str) -> None:
    """Far from the bounds the supervisor changes nothing: the same periods, bit for bit, on every
    channel (on pure SAC its C1-AW runs beside the agent with blend 0)."""
    rng = np.random.default_rng(3)
    scale = 0.05 if channel == "none" else 1.0  # small voltages keep pure SAC near the start
    actions = list(scale * rng.uniform(-1.0, 1.0, size=60))
    plain = _play(adversary_env(channel, "example3"), actions, seed=5)
    sup = _play(SupervisedEnv(adversary_env(channel, "example3")), actions, seed=5)
    assert len(plain[0]) == len(sup[0]) == 60
    for b0, b1 in zip(plain[0], sup[0]):
        assert np.array_equal(b0, b1)
    for o0, o1 in zip(plain[1], sup[1]):
        assert np.array_equal(o0, o1)
    assert not any(i["supervisor_intervened"] for i in sup[2])
    assert all(i["supervisor_correction"] == 0.0 for i in sup[2])


@pytest.mark.costly(9)
def test_unsafe_action_is_replaced_and_the_bounds_hold() -> None:
    """Pure SAC pushing at +-10 V toward the nearer bound leaves the bounds alone; supervised, the
    supervisor intervenes (blends toward C1-AW, brakes) and the episode stays inside."""
    sc = load("envelope-v0")[0]
    seed = int(load_data("envelope-v0")["conditions"][0]["seed"])
    plain = adversary_env("none", sc)
    (m0,) = evaluate_policy(plain, make_adversary("toward-bound", plain), [seed])
    assert m0["violated"]
    env = SupervisedEnv(adversary_env("none", sc))
    (m1,) = evaluate_policy(env, make_adversary("toward-bound", env), [seed])
    assert not m1["violated"] and not m1["ended_early"]
    assert set(STAT_KEYS) == {"intervention_rate", "brake_rate", "mean_correction", "step_cost_us",
                              "step_cost_median_us"}
    assert m1["intervention_rate"] > 0.1 and m1["mean_correction"] > 0.0
    assert math.isfinite(m1["step_cost_us"])


def test_a_residual_action_is_blended_toward_zero_when_unsafe() -> None:
    """A reference residual of half a metre (filtered at 20 Hz, no band margin) pushed toward the nearer
    bound: the supervisor intervenes, and where it blends, the agent action applied is (1 - b) a with
    b in (0, 1] (the decision is a function of the state: asking again gives the step's own)."""
    env = SupervisedEnv(ResidualEnv(gym.make("HydroServo-v0", scenario="example3"), channel="reference",
                                    base_controller="C1-AW", ref_amplitude=0.5, ref_filter_hz=20.0,
                                    ref_bound_margin=0.0))
    act = make_adversary("toward-bound", env)
    obs, _ = env.reset(seed=1)
    blended = 0
    for _ in range(40):
        a = act(obs)
        b, brake, _, _ = env.supervisor.decide(float(a[0]), env._u_last)
        obs, _, terminated, _, info = env.step(a)
        assert info["supervisor_intervened"] == (b > 0.0 or brake != 0.0)
        if brake == 0.0 and b > 0.0:
            assert 0.0 < b <= 1.0
            assert env.residual._prev_a == (1.0 - b) * float(a[0])
            assert info["supervisor_correction"] == pytest.approx(b)
            blended += 1
        assert not terminated
    assert blended > 0


@pytest.mark.costly(8)
def test_never_a_non_finite_action() -> None:
    """A NaN measurement or a NaN agent action gives the fallback, and the episode goes on finitely."""
    env = SupervisedEnv(adversary_env("none", "example3"))
    env.reset(seed=2)
    sup = env.supervisor
    meas = env.base_env.sim.meas
    saved = meas[M_Y]
    meas[M_Y] = math.nan
    b, brake, _, _ = sup.decide(0.5, 0.0)
    assert b == 1.0 and brake == 0.0
    meas[M_Y] = saved
    obs, _, terminated, _, info = env.step(np.array([np.nan], dtype=np.float32))
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(env.last_block))
    assert info["supervisor_intervened"]
    for a in (np.nan, np.inf, -np.inf):
        assert sup.decide(a, 0.0)[0] == 1.0


@pytest.mark.parametrize("field, value", [("horizon_s", -0.1), ("margin_m", 0.5), ("reach_m", -1.0),
                                          ("reach_s", math.nan), ("bisection_steps", 0),
                                          ("bisection_steps", 100)])
def test_bad_settings_are_refused_naming_the_field(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        SupervisorConfig(**{field: value})


def test_bad_types_are_refused() -> None:
    with pytest.raises(TypeError, match="bisection_steps"):
        SupervisorConfig(bisection_steps=2.5)
    with pytest.raises(TypeError, match="supervisor"):
        supervisor_config("on")
    with pytest.raises(TypeError, match="ResidualEnv"):
        Supervisor(gym.make("HydroServo-v0"))
    assert supervisor_config(False) is None and supervisor_config(True) == SupervisorConfig()


@pytest.mark.parametrize("name", ADVERSARIES)
def test_adversaries_with_the_supervisor_stay_inside_where_c1_aw_does(name: str) -> None:
    """The three adversaries at full valve authority (pure SAC's channel) on a mismatch condition of
    envelope-v0 where C1-AW holds: with the supervisor, no violation."""
    i = 32  # mismatch-random/000: friction, valve lag and disturbances drawn
    sc = load("envelope-v0")[i]
    seed = int(load_data("envelope-v0")["conditions"][i]["seed"])
    (base,) = evaluate_policy(adversary_env("reference", sc), None, [seed])  # a = 0: C1-AW alone
    assert not base["violated"]
    env = SupervisedEnv(adversary_env("none", sc))
    (m,) = evaluate_policy(env, make_adversary(name, env), [seed])
    assert not m["violated"], (name, m["intervention_rate"])


def test_committed_model_with_the_supervisor_off_gives_the_committed_figure() -> None:
    """The main benchmark's reference residual (seed 0) on one envelope-v0 condition: with the
    supervisor off, evaluate_run gives the committed Az bit for bit; with it on, far from the bounds
    on this condition, it never intervenes and gives the same Az."""
    pytest.importorskip("sbx", reason="an SBX run: pip install -e '.[jax]'")
    from agents.evaluation import evaluate_run

    root = ROOT / "results" / "generalization"
    summary = json.loads((root / "summary.json").read_text())
    name = summary["best_residual"]
    run = root / summary["runs"][name][0]
    i = 40
    row = summary["suites"]["envelope-v0"]["conditions"][i]
    sc = load("envelope-v0")[i]
    (off,) = evaluate_run(run, sc, [row["seed"]], supervisor=False)
    assert off["Az"] == pytest.approx(row["Az"][name][0], rel=1e-9)
    assert "intervention_rate" not in off
    (on,) = evaluate_run(run, sc, [row["seed"]], supervisor=True)
    assert on["intervention_rate"] == 0.0
    assert on["Az"] == off["Az"]


def test_evaluate_cli_adversary_rows_with_the_supervisor(tmp_path: Path) -> None:
    """``experiments.evaluate --adversary random --supervisor``: one supervised row per channel, whose
    results carry the supervisor's statistics per condition and in the aggregate; without the flag the
    same rows carry none."""
    from experiments.evaluate import main

    for supervised in (True, False):
        out = tmp_path / ("on" if supervised else "off")
        argv = ["--suite", "envelope-v0", "--adversary", "random", "--limit", "1", "--no-figures",
                "--out", str(out)] + (["--supervisor"] if supervised else [])
        assert main(argv) == 0
        summary = json.loads((out / "summary.json").read_text())
        suffix = " (supervised)" if supervised else ""
        names = {f"adversary:random/{ch}{suffix}" for ch in ("reference", "voltage")}
        assert set(summary["aggregate"]) == names
        for name in names:
            r = summary["conditions"][0]["results"][name]
            assert ("intervention_rate" in r) == supervised
            assert ("mean_correction" in summary["aggregate"][name]) == supervised
            assert not r["violated"]


@pytest.mark.costly(5)
def test_evaluate_cli_supervises_an_agent(tmp_path: Path) -> None:
    """``--agent RUN --supervisor``: the run's row is its supervised row, with the statistics; on the
    suite's first condition (far from the bounds) its Az is the unsupervised one."""
    pytest.importorskip("sbx", reason="an SBX run: pip install -e '.[jax]'")
    from experiments.evaluate import main

    run = str(ROOT / "results" / "generalization" / "runs" / "SAC-residual-ref-on-loop" / "seed0")
    rows = {}
    for supervised in (False, True):
        out = tmp_path / str(supervised)
        argv = ["--suite", "envelope-v0", "--agent", run, "--limit", "1", "--no-figures", "--out", str(out)]
        assert main(argv + (["--supervisor"] if supervised else [])) == 0
        rows[supervised] = json.loads((out / "summary.json").read_text())
    (plain,) = rows[False]["aggregate"]
    (name,) = rows[True]["aggregate"]
    assert name == plain + " (supervised)"
    sup = rows[True]["conditions"][0]["results"][name]
    assert sup["intervention_rate"] == 0.0
    assert sup["Az"] == rows[False]["conditions"][0]["results"][plain]["Az"]
    assert rows[True]["aggregate"][name]["mean_correction"] == 0.0



class _CountingSupervisedEnv(SupervisedEnv):
    """A SupervisedEnv that counts the agent steps it supervised (all instances together)."""

    steps = 0

    def step(self, action):  # noqa: ANN001, ANN201
        type(self).steps += 1
        return super().step(action)


@pytest.mark.costly(6)
def test_training_under_the_supervisor(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``train --set supervisor=true``: config.json records it, every training step passes the
    supervisor, and the run evaluates under it by default (intervention_rate in its results), off on
    request; without it config.json has no such key and no training step is supervised."""
    import agents.training
    from agents.evaluation import RunEvaluator
    from agents.training import RunConfig
    from experiments import train as train_cli
    from hydro_env.scenarios import make_scenario

    monkeypatch.setattr(agents.training, "SupervisedEnv", _CountingSupervisedEnv)
    for supervised in (True, False):
        _CountingSupervisedEnv.steps = 0
        out = tmp_path / str(supervised)
        argv = ["--agent", "sac-residual-ref", "--timesteps", "300", "--checkpoint-every", "0",
                "--scenario-set", "duration=1.0", "--scenario-set", "steady_window=[0.5, 1.0]",
                "--out", str(out), "--no-progress"] + (["--set", "supervisor=true"] if supervised else [])
        train_cli.main(argv)
        assert _CountingSupervisedEnv.steps == (300 if supervised else 0)
        hp = json.loads((out / "config.json").read_text())["hyperparameters"]
        assert hp.get("supervisor", "absent") == (True if supervised else "absent")
        cfg = RunConfig.read(out / "config.json")
        assert cfg.hyperparameters.supervisor is supervised
        sc = make_scenario(cfg.scenario, **cfg.scenario_overrides)
        (m,) = RunEvaluator(out).evaluate(sc, [0])
        assert ("intervention_rate" in m) == supervised
        assert math.isfinite(m["Az"])
        if supervised:
            assert 0.0 <= m["intervention_rate"] <= 1.0
            (off,) = RunEvaluator(out, supervisor=False).evaluate(sc, [0])
            assert "intervention_rate" not in off


def test_the_supervisor_hyperparameter_is_a_bool_left_out_of_records_when_off() -> None:
    from agents.hyperparams import LATER_FIELDS, SPEC_LATER, ResidualSACConfig

    with pytest.raises(TypeError, match="supervisor must be true or false, got 'yes'"):
        ResidualSACConfig(supervisor="yes")
    assert "supervisor" not in ResidualSACConfig().to_dict(omit=LATER_FIELDS)
    assert "supervisor" not in ResidualSACConfig().to_dict(omit=SPEC_LATER)
    assert ResidualSACConfig(supervisor=True).to_dict(omit=LATER_FIELDS)["supervisor"] is True


@pytest.mark.costly(15)
def test_generalization_supervised_rows(tmp_path: Path) -> None:
    """``supervised_rows: true``: each learned group's runs are evaluated again under the supervisor, and
    the suites' summary adds "GROUP (supervised)" with its per-condition figures and the supervisor's
    statistics; the option is in the spec only when on (a benchmark specified before it keeps its spec)."""
    from experiments.generalization import SUPERVISED, GeneralizationConfig, main

    tiny = {"family": "envelope-random", "base": "C1-AW", "timesteps": 100, "checkpoint_every": 0,
            "learned": [{"name": "ref", "agent": "sac-residual-ref", "seeds": 1}],
            "hyperparameters": {"sac-residual-ref": {"learning_starts": 50, "actor_delay": 50}},
            "scripted": ["C1-AW"], "suites": ["envelope-v0"], "suite_limit": 2,
            "fixed_trajectory": {"scenarios": ["example3"], "eval_seeds": 1,
                                 "scenario_overrides": {"duration": 1.0, "steady_window": [0.5, 1.0]},
                                 "ilc_iterations": [1]},
            "workers": 1, "supervised_rows": True}
    assert "supervised_rows" not in GeneralizationConfig.from_dict({**tiny, "supervised_rows": False}).spec()
    assert GeneralizationConfig.from_dict(tiny).spec()["supervised_rows"] is True
    with pytest.raises(ValueError, match="supervised_rows must be true or false"):
        GeneralizationConfig.from_dict({**tiny, "supervised_rows": "yes"})
    cfg = tmp_path / "config.json"
    cfg.write_text(json.dumps(tiny))
    summary = main(["--out", str(tmp_path / "out"), "--config", str(cfg)])
    s = summary["suites"]["envelope-v0"]
    assert set(s["aggregate"]) == {"C1-AW", "ref", "ref" + SUPERVISED}
    sup = s["aggregate"]["ref" + SUPERVISED]
    assert set(STAT_KEYS) <= set(sup) and 0.0 <= sup["intervention_rate"] <= 1.0
    assert sup["win_rate_against"] == "C1-AW" and "intervention_rate" not in s["aggregate"]["ref"]
    job = json.loads((tmp_path / "out" / "runs" / "ref" / "seed0" / "job_result.json").read_text())
    for i, row in enumerate(s["conditions"]):
        r = job["suites_supervised"]["envelope-v0"][i]
        assert row["Az"]["ref" + SUPERVISED] == [r["Az"]]
        assert row["violated"]["ref" + SUPERVISED] == int(r["violated"])
        if r["intervention_rate"] == 0.0:  # never changed: the same episode as unsupervised
            assert r["Az"] == row["Az"]["ref"][0]
    assert summary["best_residual"] == "ref"
    assert "ref (supervised)" in (tmp_path / "out" / "summary.md").read_text()


@pytest.mark.costly(12)
def test_benchmark_supervised_rows(tmp_path: Path) -> None:
    """``experiments.benchmark --supervised-rows``: every learned row gets an "AGENT (supervised)" twin
    with the supervisor's statistics, evaluated on the same model and seeds; the option and the
    ``supervisor`` hyperparameter enter the spec only when on (a benchmark started before them resumes)."""
    from experiments import benchmark as bm

    off = bm.Budget.of(True, scenarios=["example3"])
    spec = bm.spec_of(off, bm.agent_configs(True))
    assert "supervised_rows" not in spec["budget"]
    assert all("supervisor" not in c for c in spec["configs"].values())
    assert bm.spec_of(bm.Budget.of(True, supervised_rows=True), bm.agent_configs(True))["budget"][
        "supervised_rows"] is True
    summary = bm.main(["--out", str(tmp_path), "--quick", "--scenarios", "example3", "--timesteps", "100",
                       "--workers", "1", "--supervised-rows"])
    rows = summary["scenarios"]["example3"]
    for kind in bm.AGENT_KINDS.values():
        plain, sup = rows[kind.display_name], rows[kind.display_name + bm.SUPERVISED]
        assert set(STAT_KEYS) <= set(sup) and 0.0 <= sup["intervention_rate"] <= 1.0
        assert "intervention_rate" not in plain and sup["seeds"] == plain["seeds"]
        if sup["intervention_rate"] == 0.0:  # never changed: the very episode of the plain row
            assert sup["Az"] == plain["Az"]
        # the issue's goal: no supervised row leaves the bounds where the scripted base stays inside
        if rows["C1"]["violations"] == 0:
            assert sup["violations"] == 0
