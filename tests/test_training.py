"""experiments.train / agents.training: files written, resume, refusing incompatible models."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.training import latest_checkpoint, load_agent, make_training_env, train
from experiments import train as train_cli

SHORT = {"duration": 1.0, "steady_window": (0.5, 1.0)}


def test_train_cli_writes_model_config_monitor_and_checkpoint(tmp_path):
    out = tmp_path / "run"
    train_cli.main(["--agent", "sac-residual", "--scenario", "example3", "--timesteps", "200",
                    "--seed", "1", "--out", str(out), "--checkpoint-every", "100", "--no-progress"])
    for name in ("model.zip", "config.json", "monitor.csv"):
        assert (out / name).exists(), name
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["agent"] == "sac-residual" and cfg["seed"] == 1 and cfg["timesteps"] == 200
    assert cfg["observation_shape"] == [18] and cfg["channel"] == "voltage"
    step, model_path, buf_path = latest_checkpoint(out / "checkpoints")
    assert step == 200 and model_path.exists() and buf_path.exists()
    assert not list((out / "checkpoints").glob("*_100.*"))  # only the newest is kept
    assert not list(out.rglob("*.tmp"))  # no half-written file left behind


def test_resume_continues_from_the_last_checkpoint(tmp_path):
    out = tmp_path / "run"
    train("sac-residual-ref", "example3", 300, 0, out, checkpoint_every=150, progress_bar=False,
          stop_at=150, scenario_overrides=SHORT)
    assert not (out / "model.zip").exists()  # interrupted: no final model yet
    model = train("sac-residual-ref", "example3", 300, 0, out, resume=True, checkpoint_every=150,
                  progress_bar=False, scenario_overrides=SHORT)
    assert model.num_timesteps == 300 and model.replay_buffer.size() == 300
    assert (out / "model.zip").exists()


def test_resume_refuses_a_different_run(tmp_path):
    out = tmp_path / "run"
    train("sac-residual", "example3", 100, 0, out, checkpoint_every=100, progress_bar=False,
          scenario_overrides=SHORT)
    with pytest.raises(ValueError, match="seed"):
        train("sac-residual", "example3", 200, 1, out, resume=True, progress_bar=False,
              scenario_overrides=SHORT)


def test_loading_with_another_layout_or_scenario_fails_clearly(tmp_path):
    out = tmp_path / "run"
    train("sac-residual", "example3", 100, 0, out, checkpoint_every=0, progress_bar=False,
          scenario_overrides=SHORT)
    ok = load_agent(out, make_training_env("sac-residual", "example3"), "example3")
    assert np.isfinite(ok.predict(np.zeros(18, dtype=np.float32), deterministic=True)[0]).all()
    with pytest.raises(ValueError, match="channel"):
        load_agent(out, make_training_env("sac-residual-ref", "example3"))
    with pytest.raises(ValueError, match="scenario"):
        load_agent(out, make_training_env("sac-residual", "mismatch"), "mismatch")
    with pytest.raises(FileNotFoundError, match="config.json"):
        load_agent(tmp_path, make_training_env("sac-residual", "example3"))


def test_unknown_agent_is_rejected():
    with pytest.raises(ValueError, match="agent"):
        make_training_env("ppo", "example3")
