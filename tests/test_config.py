"""Frozen configurations passed explicitly, what config.json records, and the agent registry (issue 14)."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
from pathlib import Path

import pytest

from agents.hyperparams import ResidualSACConfig, SACConfig, read_hyperparams_file
from agents.residual import c1_command_scale
from agents.sac import AGENT_KINDS, agent_config, make_agent
from agents.training import RunConfig, RunFileError, load_run, make_training_env, resolve_config, train
from experiments import benchmark
from experiments import train as train_cli

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "results" / "benchmark" / "runs"
SHORT = {"duration": 1.0, "steady_window": (0.5, 1.0)}
# held by the environment (checked against it below) or by the process (torch_threads: set by
# make_agent for the training process), not by the model
ENV_HELD = {"agent_period_s", "torch_threads", "reference_amplitude_error_scales", "reference_filter_hz",
            "voltage_authority_factor"}
READ = {"train_freq": lambda m: m.train_freq.frequency,
        "net_arch": lambda m: list(m.policy_kwargs["net_arch"]),
        "target_entropy": lambda m: float(m.target_entropy)}


def _check_run_records_what_it_holds(run_dir: Path) -> dict:
    """Every hyperparameter in config.json equals the loaded model's (or environment's) value."""
    recorded = json.loads((run_dir / "config.json").read_text())
    cfg = RunConfig.read(run_dir / "config.json")
    env = make_training_env(cfg.agent, cfg.scenario, cfg.hyperparameters, cfg.scenario_overrides)
    model, _ = load_run(run_dir, env)
    hp = recorded["hyperparameters"]
    for name, value in hp.items():
        if name not in ENV_HELD:
            got = READ.get(name, lambda m, n=name: getattr(m, n))(model)
            assert got == value, name
    assert env.agent_period == recorded["agent_period_s"] == hp["agent_period_s"]
    sc = env.base_env.scenario
    assert math.isclose(env.ref_amplitude, hp["reference_amplitude_error_scales"] * sc.error_scale)
    assert env.ref_amplitude == recorded["ref_amplitude_m"]
    assert math.isclose(env.ref_omega, 2 * math.pi * hp["reference_filter_hz"])
    if cfg.channel == "voltage":
        assert math.isclose(env.authority_V, hp["voltage_authority_factor"] * c1_command_scale(sc))
    return hp


@pytest.mark.costly(5)
def test_a_quick_benchmark_run_records_what_its_models_hold(quick_benchmark):
    """The bug of issue 14: --quick set the actor delay to 100 after the model class had bound 2000."""
    _, tmp_path = quick_benchmark
    for agent in AGENT_KINDS:
        hp = _check_run_records_what_it_holds(tmp_path / "runs" / "example3" / agent / "seed0")
        assert hp["learning_starts"] == 100
        if agent != "sac":
            assert hp["actor_delay"] == 100
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved["meta"]["hyperparameters"]["sac-residual"]["actor_delay"] == 100


def test_a_train_cli_run_holds_its_file_and_command_line_settings(tmp_path):
    f = tmp_path / "hp.json"
    f.write_text(json.dumps({"sac-residual-ref": {"gamma": 0.9, "actor_delay": 7, "net_arch": [32, 16]},
                             "sac": {"gamma": 0.5}}))
    out = tmp_path / "run"
    train_cli.main(["--agent", "sac-residual-ref", "--timesteps", "100", "--checkpoint-every", "0",
                    "--hyperparams", str(f), "--set", "batch_size=64", "--set", "gamma=0.95",
                    "--scenario-set", "duration=1.0", "--scenario-set", "steady_window=[0.5, 1.0]",
                    "--out", str(out), "--no-progress"])
    hp = _check_run_records_what_it_holds(out)
    assert (hp["gamma"], hp["actor_delay"], hp["net_arch"], hp["batch_size"]) == (0.95, 7, [32, 16], 64)


@pytest.mark.parametrize("agent", list(AGENT_KINDS))
def test_the_defaults_are_the_committed_runs_configuration(agent):
    """The committed runs (config.json format 1, converted on read) were trained with the defaults:
    a default run today is the same run."""
    cfg = RunConfig.read(COMMITTED / "example3" / agent / "seed0" / "config.json")
    env = make_training_env(agent, "example3", scenario_overrides=SHORT)
    assert cfg.hyperparameters == resolve_config(AGENT_KINDS[agent].default_config(), env)
    model, _ = load_run(COMMITTED / "example3" / agent / "seed0")
    assert model.num_timesteps == cfg.timesteps == 20_000


def test_a_legacy_config_that_misstates_its_model_is_refused(tmp_path):
    """A format-1 quick run recorded actor_delay 100 while its model held 2000: loading says so.
    The full checkpoint is trained here (50 steps, the committed run's defaults and seed) and saved
    as the runs of format 1 were, without a recorded identity; its config.json is the committed
    format-1 one (the committed runs keep only their slim policies, which hold no actor delay)."""
    run = tmp_path / "run"
    train("sac-residual", "example3", 50, 0, run, checkpoint_every=0, progress_bar=False)
    model, _ = load_run(run)
    model.run_identity = None  # format 1 predates the identity saved in the model
    model.save(run / "model.zip")
    shutil.copyfile(COMMITTED / "example3" / "sac-residual" / "seed0" / "config.json", run / "config.json")
    load_run(run)  # the committed record is the model's, as trained
    d = json.loads((run / "config.json").read_text())
    d["hyperparameters"]["residual_actor_delay"] = 100
    (run / "config.json").write_text(json.dumps(d))
    with pytest.raises(RunFileError, match=r"model\.zip.*actor_delay: 100 in the configuration, 2000 held"):
        load_run(run)


def test_a_setting_that_does_not_reach_the_model_stops_the_run(tmp_path, monkeypatch):
    import agents.training as training

    real = training.make_agent

    def lossy(*args, **kwargs):
        model = real(*args, **kwargs)
        model.actor_delay = 2000  # the old bug: the class's import-time default won
        return model

    monkeypatch.setattr(training, "make_agent", lossy)
    with pytest.raises(RuntimeError, match="actor_delay: 100 in the configuration, 2000 held"):
        training.train("sac-residual", "example3", 50, 0, tmp_path / "run", checkpoint_every=0,
                       progress_bar=False, scenario_overrides=SHORT,
                       config=ResidualSACConfig(actor_delay=100))


def test_an_edited_config_is_detected(tmp_path):
    out = tmp_path / "run"
    train_cli.main(["--agent", "sac", "--timesteps", "50", "--checkpoint-every", "0", "--out", str(out),
                    "--scenario-set", "duration=1.0", "--scenario-set", "steady_window=[0.5, 1.0]",
                    "--no-progress"])
    d = json.loads((out / "config.json").read_text())
    d["hyperparameters"]["gamma"] = 0.5
    (out / "config.json").write_text(json.dumps(d))
    with pytest.raises(RunFileError, match=r"config\.json.*identity"):
        load_run(out)


def test_configurations_are_frozen():
    cfg = ResidualSACConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.actor_delay = 100  # the mutation that --quick used to make behind the model's back


@pytest.mark.parametrize("name, value, exc", [
    ("learning_rate", -1.0, ValueError), ("learning_rate", "0.1", TypeError),
    ("buffer_size", True, TypeError), ("buffer_size", 0, ValueError), ("gamma", 1.0, ValueError),
    ("tau", math.nan, ValueError), ("net_arch", "64", TypeError), ("net_arch", [64, 0], ValueError),
    ("ent_coef", "sometimes", ValueError), ("actor_delay", 1.5, TypeError),
    ("warmup_noise", math.inf, ValueError), ("agent_period_s", 0.0, ValueError),
])
def test_bad_hyperparameters_name_the_field_and_value(name, value, exc):
    with pytest.raises(exc, match=name):
        ResidualSACConfig(**{name: value})


def test_unknown_hyperparameters_list_the_accepted_ones():
    with pytest.raises(TypeError, match=r"actor_dealy.*accepted.*actor_delay"):
        agent_config("sac-residual", overrides={"actor_dealy": 5})
    with pytest.raises(TypeError, match="actor_delay"):  # pure SAC has no actor delay
        agent_config("sac", overrides={"actor_delay": 5})


def test_bad_hyperparameter_files_name_the_file(tmp_path):
    agents = list(AGENT_KINDS)
    f = tmp_path / "hp.json"
    for text, match in [("{nope", "not valid JSON"), ('{"ppo": {}}', r"unknown agent.*ppo"),
                        ('{"sac": 3}', "JSON object mapping agent names"), ("[1]", "JSON object")]:
        f.write_text(text)
        with pytest.raises(ValueError, match=match) as e:
            read_hyperparams_file(f, agents)
        assert str(f) in str(e.value)
    with pytest.raises(FileNotFoundError, match="missing.json"):
        read_hyperparams_file(tmp_path / "missing.json", agents)


@pytest.mark.parametrize("name", list(AGENT_KINDS))
def test_each_registered_agent_builds_its_env_and_model(name):
    kind = AGENT_KINDS[name]
    env = make_training_env(name, "example3", scenario_overrides=SHORT)
    assert env.channel == kind.channel
    model = make_agent(name, env, seed=0, config=kind.config_class(learning_starts=7))
    assert type(model) is kind.model_class("sb3") and model.learning_starts == 7
    with pytest.raises(TypeError, match=kind.config_class.__name__):
        other = ResidualSACConfig() if kind.config_class is SACConfig else SACConfig()
        make_agent(name, env, seed=0, config=other)
    assert name in benchmark.LEARNED
