"""experiments.tune: storages that cannot be opened are refused at once, the search space is the
agent's, and a tiny study writes a hyperparameter file that training accepts."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna")

from agents.sac import agent_config  # noqa: E402
from experiments.tune import main, open_storage, suggest  # noqa: E402


@pytest.mark.parametrize("url, match", [
    ("foo", "is not a URL"),
    ("", "must be an RDB URL"),
    ("sqlite:////proc/no/such/dir/x.db", "cannot be opened"),
    ("journal:/proc/no/such/dir/x.log", "cannot be opened"),
])
def test_bad_storage_is_refused(url: str, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        open_storage(url)


def test_sqlite_and_journal_storages_open(tmp_path: Path) -> None:
    for url in (f"sqlite:///{tmp_path / 's.db'}", f"journal:{tmp_path / 's.log'}"):
        storage = open_storage(url)
        optuna.create_study(study_name="x", storage=storage, load_if_exists=True)
        assert [s.study_name for s in optuna.get_all_study_summaries(storage)] == ["x"]


@pytest.mark.parametrize("agent", ["sac", "sac-residual", "sac-residual-ref"])
def test_every_suggestion_is_a_valid_configuration(agent: str) -> None:
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    for _ in range(5):
        trial = study.ask()
        overrides = suggest(trial, agent)
        cfg = agent_config(agent, overrides=overrides)   # raises on an invalid or unknown value
        assert cfg.learning_rate == overrides["learning_rate"]
        study.tell(trial, 0.0)
    assert ("voltage_authority_factor" in overrides) == (agent == "sac-residual")
    assert ("reference_filter_hz" in overrides) == (agent != "sac")


@pytest.mark.costly(6)
def test_tiny_study_writes_a_file_training_accepts(tmp_path: Path) -> None:
    from agents.hyperparams import read_hyperparams_file

    result = main(["--agent", "sac", "--scenario", "example3", "--trials", "1", "--timesteps", "20",
                   "--evaluations", "1", "--eval-seeds", "1", "--startup-trials", "1", "--quick",
                   "--out", str(tmp_path)])
    assert [t["state"] for t in result["trials"]] == ["COMPLETE"]
    assert len(result["spec"]["train_seeds"]) == 2               # never one seed per trial
    best = read_hyperparams_file(tmp_path / "best_hyperparams.json", ["sac"])
    cfg = agent_config("sac", best)
    assert cfg.batch_size == result["trials"][0]["params"]["batch_size"]
    assert json.loads((tmp_path / "trials.json").read_text())["best"]["hyperparams"] == best
    # the study lives in the journal: a second call with the same --trials adds nothing
    again = main(["--agent", "sac", "--scenario", "example3", "--trials", "1", "--timesteps", "20",
                  "--evaluations", "1", "--eval-seeds", "1", "--quick", "--out", str(tmp_path)])
    assert len(again["trials"]) == 1


def test_one_training_seed_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["--agent", "sac", "--scenario", "example3", "--trials", "1", "--timesteps", "20",
              "--seeds", "1", "--out", str(tmp_path)])
    assert "outside the allowed range [2" in capsys.readouterr().err


def test_family_objective_trains_on_draws_with_the_deployable_layout() -> None:
    """--family's objective in-process (one fixed point): training and evaluation envs draw from the
    family, and the configuration a best file would carry has the deployable layout."""
    import math

    import optuna

    from experiments.tune import trial_objective

    params = {"learning_rate": 1e-3, "batch_size": 64, "gamma": 0.98, "tau": 0.01, "net_width": 32,
              "target_entropy": -3.0, "reference_amplitude_error_scales": 3.0, "reference_filter_hz": 2.0}
    trial = optuna.trial.FixedTrial(params)
    spec = {"agent": "sac-residual-ref", "scenario": None, "family": "envelope-random", "timesteps": 20,
            "sections": None, "train_seeds": [100, 101], "eval_seeds": 1, "evaluations": 1,
            "scenario_overrides": {"duration": 1.0, "steady_window": (0.5, 1.0)}}
    az = trial_objective(trial, spec)
    assert math.isfinite(az) and az > 0.0
    config = trial.user_attrs["config"]
    assert config["observation"] == "deployable" and config["algo"] == "sb3"
    assert agent_config("sac-residual-ref", overrides=config).observation == "deployable"
