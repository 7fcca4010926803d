"""A run folder belongs to one run: refusal and overwrite, resume from this run's checkpoints only,
the monitor log rolled back, finished runs left alone, stale temporaries removed, corrupt files and
bad budgets refused with the file or field named (issue 15)."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import pytest

from agents.training import RunFileError, latest_checkpoint, load_agent, make_training_env, train
from experiments import benchmark
from experiments import train as train_cli
from tests.cli_process import CliProcess

SHORT = {"duration": 1.0, "steady_window": (0.5, 1.0)}  # 100 agent steps per episode
FAST = {"learning_starts": 50, "actor_delay": 0, "batch_size": 32, "buffer_size": 5_000}
ROOT = Path(__file__).resolve().parents[1]


def _run(agent="sac-residual", steps=200, seed=0, out=None, **kw):
    kw.setdefault("checkpoint_every", 100)
    return train(agent, "example3", steps, seed, out, progress_bar=False, scenario_overrides=SHORT, **kw)


def _monitor_rows(path: Path) -> list[dict[str, float]]:
    lines = path.read_text().splitlines()
    assert lines[0].startswith("#") and lines[1] == "r,l,t"
    return [dict(zip(("r", "l", "t"), map(float, ln.split(",")))) for ln in lines[2:] if ln]


def test_a_fresh_run_refuses_a_folder_of_another_run_and_overwrite_clears_it(tmp_path):
    out = tmp_path / "run"
    _run(steps=200, seed=0, out=out)
    with pytest.raises(FileExistsError, match="overwrite"):
        _run(steps=100, seed=1, out=out)
    assert json.loads((out / "config.json").read_text())["seed"] == 0  # untouched
    model = _run(steps=100, seed=1, out=out, overwrite=True)
    assert model.seed == 1 and json.loads((out / "config.json").read_text())["seed"] == 1
    assert latest_checkpoint(out / "checkpoints")[0] == 100  # the seed-0 checkpoint at 200 is gone


def test_resume_uses_only_this_runs_checkpoints(tmp_path):
    """The issue's defect 1 in process: another run's newer checkpoint in the folder is not resumed."""
    old, out = tmp_path / "old", tmp_path / "run"
    _run(steps=300, seed=0, out=old)  # checkpoint at 300
    _run(steps=300, seed=1, out=out, stop_at=100)  # interrupted after its checkpoint at 100
    for f in (old / "checkpoints").iterdir():
        shutil.copy(f, out / "checkpoints" / f.name)
    with pytest.warns(UserWarning, match="another run"):
        model = _run(steps=300, seed=1, out=out, resume=True)
    assert model.seed == 1 and model.num_timesteps == 300 and model.replay_buffer.size() == 300
    assert json.loads((out / "checkpoints" / "checkpoint_300.json").read_text())["seed"] == 1


def test_monitor_is_rolled_back_to_the_checkpoint_and_t_keeps_counting(tmp_path):
    out = tmp_path / "run"
    _run(steps=600, seed=0, out=out, checkpoint_every=200, stop_at=350)  # episodes logged at 100..300
    before = _monitor_rows(out / "monitor.csv")
    assert len(before) == 3
    header = (out / "monitor.csv").read_text().splitlines()[0]
    _run(steps=600, seed=0, out=out, checkpoint_every=200, resume=True)
    rows = _monitor_rows(out / "monitor.csv")
    # the episode that ended after the checkpoint at 200 is gone: 600 steps are six 100-step episodes
    assert [r["l"] for r in rows] == [100.0] * 6
    assert rows[:2] == before[:2]
    assert all(b["t"] >= a["t"] for a, b in zip(rows, rows[1:]))  # t counts from the header's t_start
    assert (out / "monitor.csv").read_text().splitlines()[0] == header


def test_a_kill_before_the_first_checkpoint_restarts_the_log(tmp_path):
    out = tmp_path / "run"
    _run(steps=600, seed=0, out=out, checkpoint_every=400, stop_at=150)  # no checkpoint yet
    with pytest.warns(UserWarning, match="restarting at step 0"):
        model = _run(steps=600, seed=0, out=out, checkpoint_every=400, resume=True)
    assert model.num_timesteps == 600
    assert [r["l"] for r in _monitor_rows(out / "monitor.csv")] == [100.0] * 6


def test_resume_of_a_finished_run_leaves_its_model_alone(tmp_path):
    out = tmp_path / "run"
    _run(steps=200, seed=0, out=out, checkpoint_every=150)  # last checkpoint at 150, final at 200
    final = out / "model.zip"
    data, mtime = final.read_bytes(), final.stat().st_mtime_ns
    model = _run(steps=200, seed=0, out=out, checkpoint_every=150, resume=True)
    assert model.num_timesteps == 200
    assert final.read_bytes() == data and final.stat().st_mtime_ns == mtime


def test_stale_temporaries_are_removed_at_start(tmp_path):
    out = tmp_path / "run"
    _run(steps=200, seed=0, out=out, stop_at=100)
    stale = [out / ".model.zip.k2j3.tmp", out / "checkpoints" / ".buffer_200.pkl.x9y.tmp"]
    for f in stale:
        f.write_bytes(b"half a file")
    with pytest.warns(UserWarning, match="interrupted write"):
        _run(steps=200, seed=0, out=out, resume=True)
    assert not any(f.exists() for f in stale) and not list(out.rglob("*.tmp"))


def test_resume_of_a_folder_without_a_run_fails_and_leaves_nothing(tmp_path, capsys):
    missing, empty = tmp_path / "missing", tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(FileNotFoundError, match="no config.json"):
        _run(out=missing, resume=True)
    assert not missing.exists()
    with pytest.raises(SystemExit) as e:
        train_cli.main(["--agent", "sac", "--timesteps", "100", "--out", str(empty), "--resume",
                        "--no-progress"])
    assert e.value.code == 2 and "no config.json" in capsys.readouterr().err
    assert list(empty.iterdir()) == []


def test_a_model_loads_only_into_its_scenario_unless_asked(tmp_path):
    out = tmp_path / "run"
    _run(steps=100, seed=0, out=out, checkpoint_every=0)
    other = make_training_env("sac-residual", "mismatch", scenario_overrides=SHORT)
    with pytest.raises(ValueError, match="scenario.*allow_scenario_mismatch"):
        load_agent(out, other)  # no scenario argument: the env's own scenario is checked
    model = load_agent(out, other, allow_scenario_mismatch=True)
    assert model.num_timesteps == 100


def test_corrupt_run_files_name_the_file(tmp_path):
    out = tmp_path / "run"
    _run(steps=200, seed=0, out=out, stop_at=100)
    buf = out / "checkpoints" / "buffer_100.pkl"
    buf.write_bytes(buf.read_bytes()[:200])
    with pytest.raises(RunFileError, match=r"buffer_100\.pkl.*truncated"):
        _run(steps=200, seed=0, out=out, resume=True)
    ckpt = out / "checkpoints" / "model_100.zip"
    ckpt.write_bytes(ckpt.read_bytes()[:300])
    with pytest.raises(RunFileError, match=r"model_100\.zip"):
        _run(steps=200, seed=0, out=out, resume=True)
    (out / "config.json").write_text("{not json")
    env = make_training_env("sac-residual", "example3", scenario_overrides=SHORT)
    with pytest.raises(RunFileError, match=r"config\.json.*not valid JSON"):
        load_agent(out, env)
    with pytest.raises(RunFileError, match=r"config\.json"):
        _run(steps=200, seed=0, out=out, resume=True)


def test_a_truncated_final_model_names_the_file(tmp_path):
    out = tmp_path / "run"
    _run(steps=100, seed=0, out=out, checkpoint_every=0)
    final = out / "model.zip"
    final.write_bytes(final.read_bytes()[:500])
    env = make_training_env("sac-residual", "example3", scenario_overrides=SHORT)
    with pytest.raises(RunFileError, match=r"model\.zip"):
        load_agent(out, env)


@pytest.mark.parametrize("kw, match", [({"seed": -1}, "seed"), ({"seed": 2**32}, "seed"),
                                       ({"seed": True}, "seed"), ({"checkpoint_every": -5}, "checkpoint"),
                                       ({"steps": 0}, "timesteps"), ({"stop_at": 0}, "stop_at")])
def test_train_budgets_and_seeds_are_range_checked(tmp_path, kw, match):
    with pytest.raises((ValueError, TypeError), match=match):
        _run(out=tmp_path / "run", **kw)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("args", [["--checkpoint-every", "-5"], ["--seed", "-1"], ["--seed", "x"],
                                  ["--timesteps", "0"], ["--set", "gamma=2"], ["--set", "nope=1"],
                                  ["--resume", "--overwrite"]])
def test_train_cli_refuses_bad_arguments_before_any_work(tmp_path, capsys, args):
    with pytest.raises(SystemExit) as e:
        train_cli.main(["--agent", "sac", "--out", str(tmp_path / "run"), *args])
    assert e.value.code == 2 and "error" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_train_cli_refuses_an_out_that_is_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(SystemExit):
        train_cli.main(["--agent", "sac", "--out", str(f)])
    assert "existing file" in capsys.readouterr().err


@pytest.mark.costly(12)
def test_kill_and_resume_in_a_folder_with_an_older_runs_checkpoints(tmp_path, capsys):
    """Defect 1 of issue 15, with a real process killed: an older run (seed 0) finished in the
    folder; a seed-1 run there must refuse without --overwrite; with it, it is SIGKILLed after its
    first checkpoint (200) once an episode after it is logged, and the older run's checkpoint (a
    newer step, 300) is put back; --resume must then finish the seed-1 run with a consistent log.
    Only the killed run is a process of its own (tests.cli_process: forked with torch imported)."""
    out, old = tmp_path / "run", tmp_path / "old"
    args = ["--agent", "sac-residual", "--no-progress", *[f"--set={k}={v}" for k, v in FAST.items()],
            "--scenario-set", "duration=1.0", "--scenario-set", "steady_window=[0.5, 1.0]"]
    train_cli.main([*args, "--seed", "0", "--timesteps", "300", "--checkpoint-every", "300",
                    "--out", str(out)])
    shutil.copytree(out, old)
    new = [*args, "--seed", "1", "--timesteps", "600", "--checkpoint-every", "200", "--out", str(out)]
    with pytest.raises(SystemExit) as refused:
        train_cli.main(new)
    assert refused.value.code == 2 and "--overwrite" in capsys.readouterr().err
    proc = CliProcess("experiments.train", [*new, "--overwrite"], tmp_path / "logs")
    record, log = out / "checkpoints" / "checkpoint_200.json", out / "monitor.csv"

    def logged_past_checkpoint() -> bool:
        try:
            return log.stat().st_size > json.loads(record.read_text())["monitor_bytes"]
        except (FileNotFoundError, json.JSONDecodeError):
            return False

    deadline = time.monotonic() + 240
    while not logged_past_checkpoint() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    proc.kill()
    assert logged_past_checkpoint() and not (out / "model.zip").exists(), "not killed in time"
    assert latest_checkpoint(out / "checkpoints")[0] == 200
    assert sum(r["l"] for r in _monitor_rows(log)) > 200  # episodes past the checkpoint: rolled back
    for f in (old / "checkpoints").iterdir():  # the older run's newer checkpoint
        shutil.copy(f, out / "checkpoints" / f.name)
    with pytest.warns(UserWarning, match="another run"):
        train_cli.main([*new, "--resume"])
    env = make_training_env("sac-residual", "example3", scenario_overrides=SHORT)
    model = load_agent(out, env)
    assert model.seed == 1 and model.num_timesteps == 600
    rows = _monitor_rows(log)
    assert sum(r["l"] for r in rows) == 600 and all(r["l"] == 100 for r in rows)
    assert all(b["t"] >= a["t"] for a, b in zip(rows, rows[1:]))


@pytest.mark.parametrize("args", [["--seeds", "0"], ["--workers", "0"], ["--timesteps", "-1"],
                                  ["--eval-seeds", "0"], ["--seeds", "two"], ["--scenarios", "nope"]])
def test_benchmark_cli_refuses_bad_budgets_before_any_work(tmp_path, capsys, args):
    with pytest.raises(SystemExit) as e:
        benchmark.main(["--out", str(tmp_path / "bench"), "--quick", *args])
    assert e.value.code == 2 and "error" in capsys.readouterr().err
    assert not (tmp_path / "bench").exists()


def test_benchmark_budget_is_validated():
    with pytest.raises(TypeError, match="timesteps"):
        benchmark.Budget(timesteps=True)
    with pytest.raises(ValueError, match="seeds"):
        benchmark.Budget(seeds=0)


def test_benchmark_cli_checks_its_out_before_any_work(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(SystemExit):
        benchmark.main(["--out", str(f), "--quick"])
    assert "existing file" in capsys.readouterr().err
    done = tmp_path / "done"
    done.mkdir()
    (done / "summary.json").write_text("{}")
    with pytest.raises(SystemExit):
        benchmark.main(["--out", str(done), "--quick"])
    assert "--overwrite" in capsys.readouterr().err and (done / "summary.json").read_text() == "{}"
    with pytest.raises(SystemExit):
        benchmark.main(["--out", str(tmp_path / "empty"), "--replot"])
    assert "summary.json is missing" in capsys.readouterr().err
