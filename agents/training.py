"""Training runs: environment construction per agent kind, checkpoints, resume and safe loading.

A run directory holds ``config.json`` (the exact configuration), ``monitor.csv`` (SB3's Monitor),
``checkpoints/`` (model + replay buffer every ``checkpoint_every`` steps, written atomically),
``model.zip`` and optional TensorBoard logs. ``load_agent`` refuses a model whose configuration
(observation layout, scenario, channel) differs from the environment it is loaded for.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor

from agents import hyperparams as hp
from agents.residual import ResidualEnv, make_residual_env
from agents.sac import ResidualSAC, make_agent
from hydro_env.atomic import atomic_write, atomic_write_json
from hydro_env.observation import OBS_FIELDS
from hydro_env.scenarios import SCENARIOS, make_scenario
from hydro_env.validation import check_choice

AGENTS = {"sac-residual": "voltage", "sac-residual-ref": "reference", "sac": "none"}
CONTROLLER_NAMES = {"sac-residual": "SAC-residual", "sac-residual-ref": "SAC-residual-ref",
                    "sac": "SAC"}


def make_training_env(agent: str, scenario: str, agent_period: float = hp.AGENT_PERIOD_S,
                      scenario_overrides: dict[str, Any] | None = None) -> ResidualEnv:
    check_choice("agent", agent, AGENTS)
    check_choice("scenario", scenario, SCENARIOS)
    overrides = dict(scenario_overrides or {})
    sc = make_scenario(scenario, **overrides)
    kw: dict[str, Any] = {"ref_filter_hz": hp.REFERENCE_FILTER_HZ,
                          "ref_amplitude": hp.REFERENCE_AMPLITUDE_ERROR_SCALES * sc.error_scale}
    if AGENTS[agent] == "voltage":
        kw["authority_factor"] = hp.VOLTAGE_AUTHORITY_FACTOR
    return make_residual_env(scenario, channel=AGENTS[agent], agent_period=agent_period,
                             residual_kwargs=kw, **overrides)


def run_config(agent: str, scenario: str, timesteps: int, seed: int, env: ResidualEnv
               ) -> dict[str, Any]:
    return {"agent": agent, "scenario": scenario, "timesteps": int(timesteps), "seed": int(seed),
            "channel": env.channel, "agent_period_s": env.agent_period,
            "authority_V": env.authority_V, "ref_amplitude_m": env.ref_amplitude,
            "observation_fields": list(OBS_FIELDS) + ["base_action", "prev_action",
                                                      "ref_correction", "ref_correction_rate"],
            "observation_shape": list(env.observation_space.shape),
            "hyperparameters": hp.hyperparameters()}


def save_model_atomic(model: SAC, path: Path) -> None:
    atomic_write(path, lambda tmp: model.save(tmp))
    # SB3 appends ".zip" when the name lacks it; the temporary name ends in ".tmp"
    if os.path.exists(f"{path}.zip"):
        os.replace(f"{path}.zip", path)


class AtomicCheckpoint(BaseCallback):
    """Model and replay buffer every ``every`` steps, each written to a temp file then renamed.

    Saved at the end of a rollout, when SB3 has stored the last transition in the buffer (at
    ``on_step`` it has not yet); the gradient step of that iteration follows the save.
    """

    def __init__(self, directory: Path, every: int) -> None:
        super().__init__()
        self.directory = Path(directory)
        self.every = int(every)
        self._next = 0

    def _on_training_start(self) -> None:
        if self.every > 0:
            self._next = (self.num_timesteps // self.every + 1) * self.every

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        if self.every > 0 and self.num_timesteps >= self._next:
            self._next = (self.num_timesteps // self.every + 1) * self.every
            self.directory.mkdir(parents=True, exist_ok=True)
            n = self.num_timesteps
            atomic_write(self.directory / f"buffer_{n}.pkl",
                         lambda tmp: self.model.save_replay_buffer(tmp))
            # the model last: a checkpoint counts only once its model file exists
            atomic_write(self.directory / f"model_{n}.zip", lambda tmp: self.model.save(tmp))
            for old in self.directory.glob("*_*.*"):  # keep the newest checkpoint only
                m = re.fullmatch(r"(model|buffer)_(\d+)\.(zip|pkl)", old.name)
                if m and int(m.group(2)) < n:
                    old.unlink()


def latest_checkpoint(directory: Path) -> tuple[int, Path, Path] | None:
    best = None
    for f in Path(directory).glob("model_*.zip"):
        m = re.fullmatch(r"model_(\d+)\.zip", f.name)
        buf = f.with_name(f"buffer_{m.group(1)}.pkl") if m else None
        if m and buf is not None and buf.exists() and (best is None or int(m.group(1)) > best[0]):
            best = (int(m.group(1)), f, buf)
    return best


def check_compatible(config: dict[str, Any], env: ResidualEnv, scenario: str | None = None) -> None:
    """Raise ValueError naming what differs between a saved configuration and this environment."""
    want = {"observation_shape": list(env.observation_space.shape), "channel": env.channel}
    if scenario is not None:
        want["scenario"] = scenario
    for key, value in want.items():
        if config.get(key) != value:
            raise ValueError(f"model was trained with {key} = {config.get(key)!r}, but this "
                             f"environment has {key} = {value!r}; retrain or load the matching run")


def load_agent(run_dir: str | os.PathLike, env: ResidualEnv, scenario: str | None = None) -> SAC:
    run_dir = Path(run_dir)
    cfg_path = run_dir / "config.json"
    if not cfg_path.exists():
        raise FileNotFoundError(f"{cfg_path} is missing: not a training run directory")
    config = json.loads(cfg_path.read_text())
    check_compatible(config, env, scenario)
    cls = ResidualSAC if config["agent"] != "sac" else SAC
    return cls.load(run_dir / "model.zip", env=env)


def train(agent: str, scenario: str, timesteps: int, seed: int, out: str | os.PathLike,
          resume: bool = False, checkpoint_every: int = 5_000, tensorboard: bool = False,
          progress_bar: bool = True, stop_at: int | None = None,
          scenario_overrides: dict[str, Any] | None = None) -> SAC:
    """Train one agent; ``stop_at`` ends early (as an interruption would), for resume tests."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env = make_training_env(agent, scenario, scenario_overrides=scenario_overrides)
    config = run_config(agent, scenario, timesteps, seed, env)
    config["scenario_overrides"] = {k: list(v) if isinstance(v, tuple) else v
                                    for k, v in (scenario_overrides or {}).items()}
    ckpt_dir = out / "checkpoints"
    monitored = Monitor(env, str(out / "monitor.csv"), override_existing=not resume)
    tb = str(out / "tb") if tensorboard else None
    found = latest_checkpoint(ckpt_dir) if resume else None
    if resume:
        old = json.loads((out / "config.json").read_text())
        for key in ("agent", "scenario", "seed", "observation_shape", "channel"):
            if old.get(key) != config.get(key):
                raise ValueError(f"--resume: {key} = {config.get(key)!r} differs from the run's "
                                 f"{old.get(key)!r}")
    if found is not None:
        _, model_path, buf_path = found
        cls = ResidualSAC if agent != "sac" else SAC
        model = cls.load(model_path, env=monitored, tensorboard_log=tb)
        model.load_replay_buffer(buf_path)
        done = model.num_timesteps
    else:
        model = make_agent(agent, monitored, seed=seed, tensorboard_log=tb)
        done = 0
        atomic_write_json(out / "config.json", config)
    target = timesteps if stop_at is None else min(stop_at, timesteps)
    if target > done:
        model.learn(total_timesteps=target - done, reset_num_timesteps=found is None,
                    callback=AtomicCheckpoint(ckpt_dir, checkpoint_every), progress_bar=progress_bar)
    if stop_at is None or stop_at >= timesteps:
        save_model_atomic(model, out / "model.zip")
    return model
