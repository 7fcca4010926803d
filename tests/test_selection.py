"""Snapshots at every checkpoint and the checkpoint chosen on held-out family draws (agents.selection)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from agents.sac import agent_config
from agents.selection import (
    SELECTED_MODEL,
    CheckpointSelection,
    read_selection,
    select_checkpoint,
    validation_scenarios,
)
from agents.training import RunFileError, snapshot_files, train

FAST = {"observation": "deployable", "base_controller": "C1-AW", "learning_starts": 50, "actor_delay": 0,
        "batch_size": 32, "buffer_size": 5_000}


def _train(out: Path, steps: int = 300, **kw):
    cfg = agent_config("sac-residual-ref", overrides=FAST)
    return train("sac-residual-ref", None, steps, 0, out, checkpoint_every=100, progress_bar=False,
                 config=cfg, family="envelope-random", **kw)


def _params(model) -> list[np.ndarray]:
    return [p.detach().cpu().numpy().copy() for p in model.policy.parameters()]


@pytest.fixture(scope="module")
def snap_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    out = tmp_path_factory.mktemp("snap_run")
    return out, _train(out, snapshots=True)


def test_snapshots_keep_every_checkpoint_s_model_and_leave_the_training_alone(snap_run, tmp_path) -> None:
    from agents.training import load_run

    out, model = snap_run
    assert [n for n, _ in snapshot_files(out)] == [100, 200, 300]
    plain = _train(tmp_path / "plain")  # the same run without snapshots
    assert not (tmp_path / "plain" / "snapshots").exists()
    for a, b in zip(_params(model), _params(plain)):
        np.testing.assert_array_equal(a, b)
    first, _ = load_run(out, model_file="snapshots/model_100.zip")
    assert first.num_timesteps == 100
    assert any(not np.array_equal(a, b) for a, b in zip(_params(first), _params(model)))


def test_resume_drops_the_snapshots_of_the_training_it_replays(tmp_path) -> None:
    out = tmp_path / "run"
    _train(out, snapshots=True, stop_at=100)
    assert [n for n, _ in snapshot_files(out)] == [100]
    stray = out / "snapshots" / "model_250.zip"  # as if written by a training cut before its record
    stray.write_bytes((out / "snapshots" / "model_100.zip").read_bytes())
    _train(out, snapshots=True, resume=True)
    assert [n for n, _ in snapshot_files(out)] == [100, 200, 300]


def test_the_selection_keeps_the_lowest_geometric_mean_Az_by_an_independent_replay(snap_run) -> None:
    from agents.evaluation import evaluate_run

    out, _ = snap_run
    rule = CheckpointSelection(draws=2, seed0=40_000, from_step=200)
    record = select_checkpoint(out, rule)
    assert sorted(record["candidates"]) == ["200", "300"]  # 100 is before from_step; 300 is the final model
    assert record["candidates"]["300"]["file"] == "model.zip"
    scenarios = validation_scenarios("envelope-random", rule)
    by_hand = {}
    for step, c in record["candidates"].items():
        az = [evaluate_run(out, sc, [seed], model_file=c["file"])[0]["Az"]
              for sc, seed in zip(scenarios, rule.seeds)]
        assert az == c["Az"]
        by_hand[step] = math.prod(az) ** (1.0 / len(az))
        assert c["geo_mean_Az"] == pytest.approx(by_hand[step], rel=1e-12)
    assert str(record["chosen_step"]) == min(by_hand, key=lambda k: (record["candidates"][k]["violations"],
                                                                    by_hand[k]))
    chosen = out / record["chosen_file"]
    assert (out / SELECTED_MODEL).read_bytes() == chosen.read_bytes()
    # the run's agent is now the selected model, for evaluate_run and the suites alike
    assert evaluate_run(out, scenarios[0], [rule.seeds[0]])[0]["Az"] == record["candidates"][
        str(record["chosen_step"])]["Az"][0]
    # the same rule again reads the record; another rule chooses again
    mtime = (out / "selection.json").stat().st_mtime_ns
    assert select_checkpoint(out, rule) == record and (out / "selection.json").stat().st_mtime_ns == mtime
    again = select_checkpoint(out, CheckpointSelection(draws=1, seed0=40_000, from_step=0))
    assert sorted(again["candidates"], key=int) == ["100", "200", "300"]
    assert read_selection(out) == again


def test_a_run_another_process_holds_is_refused_and_left_as_it_was(snap_run) -> None:
    """The selection writes into the run folder under its lock: while another holder has it (a
    resumed training, another selection), it is refused in one line naming the holder's pid. flock
    locks belong to open files, so a second open in this process conflicts as another process would."""
    import os

    from agents.output_folder import LOCK_FILE, FolderLockedError, hold_folder

    out, _ = snap_run
    def files() -> dict[str, int]:
        return {p.name: p.stat().st_mtime_ns for p in out.iterdir() if p.is_file() and p.name != LOCK_FILE}

    before = files()
    with hold_folder(out, "train"):
        with pytest.raises(FolderLockedError, match=rf"in use by process {os.getpid()} "):
            select_checkpoint(out, CheckpointSelection(draws=1, seed0=40_100, from_step=0))
    assert files() == before


@pytest.mark.parametrize(("kw", "match"), [
    ({"draws": 0}, "draws = 0 is outside"),
    ({"seed0": 9_000_000}, "seed0 = 9000000 is outside"),
    ({"seed0": 7_999_990, "draws": 32}, "reaches the suites' seeds"),
    ({"from_step": -1}, "from_step = -1 is outside"),
])
def test_bad_selection_rules_are_refused_naming_the_value(kw, match) -> None:
    with pytest.raises(ValueError, match=match):
        CheckpointSelection(**kw)


def test_unknown_selection_entries_and_foreign_models_are_refused(snap_run, tmp_path) -> None:
    from agents.evaluation import RunEvaluator

    out, _ = snap_run
    with pytest.raises(ValueError, match=r"unknown entries \['every'\]"):
        CheckpointSelection.from_dict({"every": 5})
    with pytest.raises(ValueError, match="inside the run folder"):
        RunEvaluator(out, "../elsewhere.zip")
    with pytest.raises(FileNotFoundError, match="model_999.zip does not exist"):
        RunEvaluator(out, "snapshots/model_999.zip")
    other = tmp_path / "other"
    cfg = agent_config("sac-residual-ref", overrides=FAST)
    train("sac-residual-ref", None, 100, 1, other, checkpoint_every=0, progress_bar=False, config=cfg,
          family="envelope-random")
    (out / "snapshots" / "model_7.zip").write_bytes((other / "model.zip").read_bytes())
    try:
        with pytest.raises(RunFileError, match="belongs to another run"):
            RunEvaluator(out, "snapshots/model_7.zip")
    finally:
        (out / "snapshots" / "model_7.zip").unlink()


def test_a_run_off_any_family_has_nothing_to_choose_on(tmp_path) -> None:
    out = tmp_path / "run"
    cfg = agent_config("sac-residual-ref", overrides={"learning_starts": 50, "actor_delay": 0,
                                                      "batch_size": 32})
    train("sac-residual-ref", "example3", 100, 0, out, checkpoint_every=0, progress_bar=False, config=cfg,
          scenario_overrides={"duration": 1.0, "steady_window": (0.5, 1.0)})
    with pytest.raises(ValueError, match="not trained on a family"):
        select_checkpoint(out, CheckpointSelection(draws=1))


def test_training_further_drops_the_selection_of_the_shorter_run(tmp_path) -> None:
    from agents.training import SELECTION_FILE

    out = tmp_path / "run"
    _train(out, steps=200, snapshots=True)
    rule = CheckpointSelection(draws=1, from_step=0)
    assert sorted(select_checkpoint(out, rule)["candidates"], key=int) == ["100", "200"]
    _train(out, steps=300, snapshots=True, resume=True)  # the budget grows: the choice is void
    assert not (out / SELECTION_FILE).exists() and not (out / SELECTED_MODEL).exists()
    record = select_checkpoint(out, rule)
    assert sorted(record["candidates"], key=int) == ["100", "200", "300"] and record["timesteps"] == 300
