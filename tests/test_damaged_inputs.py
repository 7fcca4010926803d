"""Damaged inputs, resume safety and small defects (issue 29, items 3, 5, 6, 8, 9, 10, 11, 12): each a
one-line refusal naming the file and what is wrong, nothing written or changed."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from agents.residual import make_residual_env
from hydro_env import suites
from hydro_env.measurement import M_V
from tests.cli_process import run_cli


# ----------------------------------------------------------------------------- item 9: frozen suites
@pytest.fixture
def suite_dir(tmp_path: Path, monkeypatch) -> Path:
    d = tmp_path / "suite_data"
    shutil.copytree(suites.DATA_DIR, d)
    monkeypatch.setattr(suites, "DATA_DIR", d)
    return d


def _edit_condition(d: Path, index: int, edit) -> str:
    p = d / "envelope-v0.json"
    data = json.loads(p.read_text())
    edit(data["conditions"][index])
    p.write_text(json.dumps(data, indent=1) + "\n")
    return data["conditions"][index]["id"]


@pytest.mark.parametrize("damage", ["missing", "empty", "truncated", "not an object"])
def test_a_missing_or_damaged_suite_file_is_one_line_naming_it(suite_dir, damage):
    p = suite_dir / "envelope-v0.json"
    if damage == "missing":
        p.unlink()
    elif damage == "empty":
        p.write_text("")
    elif damage == "truncated":
        p.write_bytes(p.read_bytes()[:5000])
    else:
        p.write_text("[1, 2]")
    with pytest.raises(suites.SuiteFileError) as e:
        suites.load("envelope-v0")
    assert str(p) in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("edit", [lambda c: c["draw"]["overrides"].__setitem__("y0", 0.001),
                                  lambda c: c.__setitem__("seed", c["seed"] + 1),
                                  lambda c: c["draw"].pop("reference")],
                         ids=["y0", "seed", "reference deleted"])
def test_an_edited_condition_is_caught_by_its_digest_naming_file_and_condition(suite_dir, edit):
    cid = _edit_condition(suite_dir, 3, edit)
    with pytest.raises(suites.SuiteFileError, match=r"condition " + cid + ": its fields do not match") as e:
        suites.load("envelope-v0")
    assert str(suite_dir / "envelope-v0.json") in str(e.value)
    assert "numpy" not in str(e.value)  # not diagnosed as a changed random stream


def test_a_condition_without_a_field_is_named(suite_dir):
    cid = _edit_condition(suite_dir, 5, lambda c: c.pop(suites.CONDITION_DIGEST))
    with pytest.raises(suites.SuiteFileError, match=r"condition " + cid + ": the fields .* are wanted"):
        suites.load_data("envelope-v0")


def test_the_committed_suites_carry_a_digest_of_every_condition():
    for name in suites.SUITES:
        for c in suites.load_data(name)["conditions"]:
            assert c[suites.CONDITION_DIGEST] == suites.condition_digest(c)


# ----------------------------------------------------------------------------- item 12: NaN hold
def test_the_residual_envs_base_controller_holds_a_nan_measurement_and_counts_it():
    """The compiled block (agents.residual) holds the last finite value too, and says so in info."""
    env = make_residual_env("example3")
    env.reset(seed=0)
    for _ in range(5):
        *_, info = env.step(np.zeros(1))
    assert info["measurement_held"] == 0
    env.unwrapped.sim.meas[M_V] = math.nan  # the next period's measurement: a dropout of v
    *_, info = env.step(np.zeros(1))
    assert info["measurement_held"] == 1 and env.c1.held_periods == 1
    assert math.isfinite(info["u_base"]) and info["u_base"] != 0.0
    assert np.isfinite(env.c1.state).all()
    *_, info = env.step(np.zeros(1))
    assert info["measurement_held"] == 0 and math.isfinite(info["u_base"])


# ----------------------------------------------------------------------------- training runs
SHORT_ARGS = ["--agent", "sac-residual", "--seed", "0", "--no-progress", "--scenario-set", "duration=1.0",
              "--scenario-set", "steady_window=[0.5, 1.0]"]
SHORT = {"duration": 1.0, "steady_window": (0.5, 1.0)}  # 100 agent steps per episode


def _train_cli(out: Path, *args: str) -> None:
    from experiments import train as train_cli

    train_cli.main([*SHORT_ARGS, "--out", str(out), *args])


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _refused(capsys, call, *, code: int = 2) -> str:
    with pytest.raises(SystemExit) as e:
        call()
    assert e.value.code == code
    err = capsys.readouterr().err.strip().splitlines()
    assert "Traceback" not in "\n".join(err), err
    assert [ln for ln in err if ": error: " in ln] == err[-1:], err  # one error line (after a usage)
    return err[-1]


def test_resume_past_a_finished_run_without_checkpoints_is_refused_and_keeps_it(tmp_path, capsys):
    """Item 3: no checkpoint to continue from, so training on would retrain from 0 and replace the
    finished model: refused, one line, the folder unchanged."""
    out = tmp_path / "run"
    _train_cli(out, "--timesteps", "200", "--checkpoint-every", "0")
    capsys.readouterr()
    before = _snapshot(out)
    msg = _refused(capsys, lambda: _train_cli(out, "--timesteps", "600", "--checkpoint-every", "0",
                                              "--resume"))
    assert "finished run of 200 steps" in msg and "no checkpoint" in msg
    assert _snapshot(out) == before


def test_the_cli_budget_bound_is_the_training_bound():
    from agents import cli_args as cli
    from agents.training import TIMESTEPS_MAX

    assert cli.TIMESTEPS_MAX == TIMESTEPS_MAX == 10**9


@pytest.mark.parametrize("steps", ["99999999999999999999999", "1000000001"])
def test_train_cli_bounds_the_budget(tmp_path, capsys, steps):
    """Item 8: a budget no run could finish is refused with the bound, before anything exists."""
    msg = _refused(capsys, lambda: _train_cli(tmp_path / "run", "--timesteps", steps))
    assert "[1, 1000000000]" in msg
    assert not (tmp_path / "run").exists()


def test_train_api_and_a_configuration_bound_the_budget(tmp_path):
    from agents.training import train
    from experiments.generalization import GeneralizationConfig

    bound = rf"timesteps = {10**30} is outside the allowed range \[1, 1000000000\]"
    with pytest.raises(ValueError, match=bound):
        train("sac-residual", "example3", 10**30, 0, tmp_path / "run")
    assert not (tmp_path / "run").exists()
    from agents.config_layers import load_layered
    from experiments.generalization import DEFAULT_CONFIG

    d = load_layered(DEFAULT_CONFIG)
    d.pop("extends", None)
    with pytest.raises(ValueError, match=bound):
        GeneralizationConfig.from_dict({**d, "timesteps": 10**30})


def test_a_monitor_row_replaced_by_same_length_garbage_is_refused_on_resume(tmp_path, capsys):
    """Item 10: the checkpoint records a digest of the log's rows up to it."""
    from agents.training import train

    out = tmp_path / "run"
    train("sac-residual", "example3", 400, 0, out, checkpoint_every=300, stop_at=350, progress_bar=False,
          scenario_overrides=SHORT)
    monitor = out / "monitor.csv"
    lines = monitor.read_bytes().split(b"\n")
    row = lines[3]  # the second episode, before the checkpoint at step 300
    lines[3] = b"x" * len(row)
    monitor.write_bytes(b"\n".join(lines))
    before = _snapshot(out)
    msg = _refused(capsys, lambda: _train_cli(out, "--timesteps", "400", "--checkpoint-every", "300",
                                              "--resume"))
    assert str(monitor) in msg and "sha256" in msg
    assert _snapshot(out) == before


def test_config_json_names_each_observation_field_once_and_old_runs_keep_their_identity(tmp_path):
    """Item 11: the agent's own previous action is "prev_agent_action"; a run recorded with a second
    "prev_action" reads with today's names and the identity it recorded."""
    from agents.training import RunConfig, check_compatible, make_training_env, train

    out = tmp_path / "run"
    train("sac-residual", "example3", 100, 0, out, checkpoint_every=0, progress_bar=False,
          scenario_overrides=SHORT)
    fields = json.loads((out / "config.json").read_text())["observation_fields"]
    assert len(set(fields)) == len(fields) and fields.count("prev_action") == 1
    assert "prev_agent_action" in fields
    old = sorted((Path(__file__).parents[1] / "results").glob("generalization*/runs/*/seed0/config.json"))
    assert old, "a committed run is wanted"
    raw = json.loads(old[0].read_text())
    assert raw["observation_fields"].count("prev_action") == 2  # recorded before the rename
    cfg = RunConfig.read(old[0])
    assert cfg.identity() == raw["identity"]
    assert cfg.observation_fields.count("prev_action") == 1
    env = make_training_env(cfg.agent, cfg.scenario, cfg.hyperparameters, cfg.scenario_overrides,
                            family=cfg.family)
    check_compatible(cfg, env)  # today's env has today's names


@pytest.mark.costly(6)
def test_the_stale_temporary_notice_is_one_line(tmp_path):
    """Item 11: the notice is printed once, on one line (not the warning and its source line); the
    CLI in a process of its own (tests.cli_process), so that pytest's warning capture does not hide
    what a user sees."""
    from agents.training import train

    out = tmp_path / "run"
    train("sac-residual", "example3", 200, 0, out, checkpoint_every=100, stop_at=100, progress_bar=False,
          scenario_overrides=SHORT)  # interrupted at step 100
    (out / ".model.zip.k2j3.tmp").write_bytes(b"half a file")
    proc = run_cli("experiments.train", [*SHORT_ARGS, "--out", str(out), "--timesteps", "200",
                                         "--checkpoint-every", "100", "--resume"], tmp_path / "logs")
    assert proc.poll() == 0, proc.stderr
    err = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    notices = [ln for ln in err if ".model.zip.k2j3.tmp" in ln]
    assert len(notices) == 1 and ": warning: removed " in notices[0], err
    assert not any("model = train(" in ln for ln in err), err


# ----------------------------------------------------------------------------- the generalisation benchmark
TINY = {"family": "envelope-random", "base": "C1-AW", "timesteps": 100, "checkpoint_every": 0,
        "learned": [{"name": "SAC-residual-ref", "agent": "sac-residual-ref", "seeds": 1}],
        "hyperparameters": {"sac-residual-ref": {"learning_starts": 50, "actor_delay": 50}},
        "scripted": ["C1-AW"], "suites": ["envelope-v0"], "suite_limit": 2,
        "fixed_trajectory": {"scenarios": ["example3"], "eval_seeds": 1,
                             "scenario_overrides": {"duration": 1.5, "steady_window": [0.5, 1.5]},
                             "ilc_iterations": [1]},
        "workers": 1}


@pytest.fixture(scope="module")
def tiny_benchmark(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A complete benchmark of a custom configuration (not the default one)."""
    from experiments.generalization import main

    d = tmp_path_factory.mktemp("generalization")
    cfg = d / "custom.json"
    cfg.write_text(json.dumps(TINY))
    main(["--out", str(d / "out"), "--config", str(cfg)])
    return d / "out"


@pytest.fixture
def benchmark_copy(tiny_benchmark: Path, tmp_path: Path) -> Path:
    out = tmp_path / "out"
    shutil.copytree(tiny_benchmark, out)
    return out


def _summarize(out: Path, *extra: str) -> dict:
    from experiments.generalization import main

    return main(["--out", str(out), "--summarize", *extra])


def test_summarize_without_config_uses_the_stored_specification(benchmark_copy: Path):
    """Item 11: the folder was made with a custom configuration; its stored spec is used."""
    before = json.loads((benchmark_copy / "summary.json").read_text())
    summary = _summarize(benchmark_copy)
    assert summary["suites"] == before["suites"] and summary["complete"]
    assert summary["meta"]["summarized_by"].endswith("--summarize")


RESULT_FILES = ["scripted/C1-AW.json", "runs/SAC-residual-ref/seed0/job_result.json", "ilc/example3.json",
                "generalization_spec.json"]


@pytest.mark.parametrize("name", RESULT_FILES)
@pytest.mark.parametrize("damage", ["truncated", "wrong structure"])
def test_summarize_refuses_a_damaged_input_naming_it_and_changes_nothing(benchmark_copy, capsys, name,
                                                                       damage):
    """Item 6: one line naming the file, exit status 2, the folder as it was."""
    f = benchmark_copy / name
    if damage == "truncated":
        f.write_bytes(f.read_bytes()[: len(f.read_bytes()) // 2])
    else:
        f.write_text(json.dumps({"name": "C1-AW", "scenario": "example3"}))
    before = _snapshot(benchmark_copy)
    msg = _refused(capsys, lambda: _summarize(benchmark_copy))
    assert str(f) in msg and "differs from" not in msg  # what is wrong with it, not another design
    assert _snapshot(benchmark_copy) == before


def test_summarize_refuses_a_garbage_training_log_before_writing_anything(benchmark_copy, capsys):
    """Item 6: a monitor.csv that is not text: refused, and summary.json, summary.md and the figures
    are those of before (every input is read before the first write)."""
    log = benchmark_copy / "runs" / "SAC-residual-ref" / "seed0" / "monitor.csv"
    log.write_bytes(b"#{\"t_start\": 1}\nr,l,t\n\xff\xfe\x00garbage\n")
    before = _snapshot(benchmark_copy)
    msg = _refused(capsys, lambda: _summarize(benchmark_copy))
    assert str(log) in msg
    assert _snapshot(benchmark_copy) == before


def test_generalization_checks_the_jax_extra_before_any_work(tmp_path, capsys, monkeypatch):
    """Item 5: a group on algo = "sbx" without SBX installed (simulated): one line naming the extra,
    nothing created."""
    from agents import cli_args as cli
    from experiments.generalization import main

    monkeypatch.setattr(cli, "module_installed", lambda name: name not in ("sbx", "jax"))
    cfg = tmp_path / "sbx.json"
    cfg.write_text(json.dumps({**TINY, "hyperparameters": {"sac-residual-ref": {"algo": "sbx"}}}))
    msg = _refused(capsys, lambda: main(["--out", str(tmp_path / "out"), "--config", str(cfg)]))
    assert "learned group 'SAC-residual-ref' (algo = 'sbx') needs SBX" in msg and '.[jax]' in msg
    assert not (tmp_path / "out").exists()


def test_a_directory_or_missing_file_as_an_input_is_one_line(tmp_path, capsys):
    """Item 6: --config DIR, --hyperparams DIR, a missing --hyperparams file: one line, nothing made."""
    from experiments import generalization, tune

    msg = _refused(capsys, lambda: generalization.main(["--out", str(tmp_path / "g"), "--config",
                                                        str(tmp_path)]))
    assert "--config" in msg and "is a directory" in msg
    msg = _refused(capsys, lambda: _train_cli(tmp_path / "t", "--timesteps", "100", "--hyperparams",
                                              str(tmp_path)))
    assert "--hyperparams" in msg and "is a directory" in msg
    msg = _refused(capsys, lambda: tune.main(["--agent", "sac-residual", "--scenario", "example3",
                                              "--trials", "1", "--timesteps", "100", "--out",
                                              str(tmp_path / "tune"), "--hyperparams",
                                              str(tmp_path / "missing.json")]))
    assert "--hyperparams" in msg and "does not exist" in msg
    assert not any((tmp_path / n).exists() for n in ("g", "t", "tune"))


@pytest.mark.parametrize("name", ["config.json", "model.zip"])
def test_evaluate_refuses_a_damaged_run_in_one_line_and_creates_nothing(tiny_benchmark, tmp_path, capsys,
                                                                       name):
    """Item 6: a truncated config.json or model.zip under --agent: the RunFileError's one line, not a
    worker's traceback, and no --out."""
    from experiments import evaluate

    run = tmp_path / "run"
    shutil.copytree(tiny_benchmark / "runs" / "SAC-residual-ref" / "seed0", run)
    f = run / name
    f.write_bytes(f.read_bytes()[: len(f.read_bytes()) // 2])
    msg = _refused(capsys, lambda: evaluate.main(["--suite", "envelope-v0", "--agent", str(run), "--out",
                                                  str(tmp_path / "eval"), "--limit", "1"]))
    assert str(f) in msg
    assert not (tmp_path / "eval").exists()


# ----------------------------------------------------------------------------- item 11: small defects
def test_u_max_is_bounded_with_the_field_and_range_named():
    import gymnasium as gym

    want = r"^u_max = 1e\+300 is outside the allowed range \(0\.0, 1000000\.0\]$"
    with pytest.raises(ValueError, match=want):
        gym.make("HydroServo-v0", u_max=1e300)


def test_train_checks_the_jax_extra_of_a_hyperparameter_set_before_any_work(tmp_path, capsys, monkeypatch):
    """Item 5 in train: algo = "sbx" from --set (not only --algo) without SBX (simulated)."""
    from agents import cli_args as cli

    monkeypatch.setattr(cli, "module_installed", lambda name: name not in ("sbx", "jax"))
    msg = _refused(capsys, lambda: _train_cli(tmp_path / "run", "--timesteps", "100", "--set", "algo=sbx"))
    assert "algo = 'sbx' needs SBX" in msg and ".[jax]" in msg
    assert not (tmp_path / "run").exists()
