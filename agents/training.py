"""Training runs: environment construction per agent kind, the run folder's lifecycle, safe loading.

A run folder belongs to one run. It holds ``config.json`` (the run's configuration, with the
hyperparameters its model holds and the run's identity hash), ``monitor.csv`` (SB3's Monitor),
``checkpoints/`` (model, replay buffer and a record every ``checkpoint_every`` steps, each written
atomically), ``model.zip``, optional TensorBoard logs (``tb/``) and, with ``snapshots=True``, the
model at every checkpoint in ``snapshots/model_<step>.zip`` (the candidates of
agents.selection). The rules:

- a fresh run refuses a folder that holds another run's files, unless ``overwrite`` (which deletes
  those files first: config.json, model.zip, monitor.csv, checkpoints/, tb/; nothing else);
- a fresh run or one resumed from step N deletes the snapshots after N: they belong to a training
  that is replayed; a run that trains further deletes its checkpoint selection (it chose among
  the models of a shorter run);
- a checkpoint counts once its record ``checkpoint_<step>.json`` exists (written last), which holds
  the run's identity (config hash, seed), the step and the length of ``monitor.csv`` at that step;
  ``resume`` accepts only checkpoints of this identity, rolls ``monitor.csv`` back to the recorded
  length and keeps its ``t`` column counting from the header's ``t_start``;
- ``resume`` of a finished run (``model.zip`` at or past the budget) returns that model and writes
  nothing; ``resume`` of a folder without ``config.json`` raises before creating anything;
- stale temporary files (``*.tmp``) of an interrupted write are removed when a run starts;
- the folder is claimed (agents.output_folder: ``owner.json`` names the run's identity) once the
  settings are valid and locked while the run writes: a second process is refused with the
  holder's pid, and the folder of another job (an evaluation's, say) is refused, not mixed with;
  the stale temporaries are removed under the lock, so never a live writer's.

``load_run`` (and its thin wrapper ``load_agent``) refuses a model whose recorded observation
layout, channel, agent period or scenario differs from the environment it is loaded for (a
cross-scenario evaluation passes ``allow_scenario_mismatch=True``), and a model whose held
hyperparameters differ from its ``config.json``. A corrupt run file raises ``RunFileError`` naming
the file and what is wrong. Where a run keeps only the slim policy of a model (agents.policy_file:
``policy.npz`` for ``model.zip``, ``selected_policy.npz`` for ``selected_model.zip``), ``load_run``
loads that (it acts deterministically, as the full model does, bit for bit); training on from it
(``resume``) is refused: it needs the full checkpoint.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
import shutil
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.monitor import Monitor

from agents.hyperparams import LATER_FIELDS, ResidualSACConfig, SACConfig, check_int
from agents.output_folder import LOCK_FILE, FolderLockedError, claim_folder, held_by
from agents.policy_file import PolicyFileError, SlimModel, read_policy, slim_name
from agents.residual import ResidualEnv
from agents.sac import AGENT_KINDS, AgentKind, agent_kind, config_differences, make_agent, saved_backend
from agents.supervisor import SupervisedEnv, SupervisorConfig
from hydro_env.atomic import atomic_write, atomic_write_json, atomic_write_text
from hydro_env.curriculum import WideningCurriculum
from hydro_env.families import FAMILY_NAMES, get_family
from hydro_env.scenario import Scenario
from hydro_env.scenarios import SCENARIOS
from hydro_env.validation import check_choice

CONFIG_FORMAT = 2           # config.json without "format" is format 1 (converted on read)
SEED_MAX = 2**32 - 1        # numpy's seeds are unsigned 32-bit integers
# the largest step budget: 10**9 agent steps of 10 ms are 116 days of simulated plant time, three
# orders above the largest committed run (600,000); a budget above it could not finish
TIMESTEPS_MAX = 10**9
# the agent's own previous action, appended by ResidualEnv; runs recorded before the rename call it
# "prev_action" a second time (after the env's previous applied action): identity() hashes that name
AGENT_PREV_ACTION, LEGACY_PREV_ACTION = "prev_agent_action", "prev_action"
FINAL_MODEL = "model.zip"
SNAPSHOT_DIR = "snapshots"
SELECTION_FILE = "selection.json"       # agents.selection's record and the model it chose
SELECTED_MODEL = "selected_model.zip"
FINAL_POLICY = slim_name(FINAL_MODEL)   # the slim policies (agents.policy_file) kept in their stead
SELECTED_POLICY = slim_name(SELECTED_MODEL)
RUN_ENTRIES = ("config.json", FINAL_MODEL, "monitor.csv", "checkpoints", "tb", SNAPSHOT_DIR,
               SELECTION_FILE, SELECTED_MODEL, FINAL_POLICY, SELECTED_POLICY)
TRAIN_JOB = "train"                     # the job named in a run folder's owner.json
# a run folder's entries before owner.json existed: the run's and the result a benchmark wrote beside it
RUN_LEGACY = (*RUN_ENTRIES, "job_result.json")


class RunFileError(ValueError):
    """A run file that cannot be used; the message names the file and what is wrong."""


class RunMismatchError(ValueError):
    """A resume whose arguments describe another run than the one in the folder."""


def residual_env(agent: str, scenario: str | Scenario | None, config: SACConfig,
                 scenario_overrides: dict[str, Any] | None = None, family: str | None = None,
                 authority_V: float | str | None = None, ref_amplitude: float | None = None
                 ) -> ResidualEnv:
    """The residual environment of ``agent`` (its channel, base controller and observation layout
    from ``config``) on ``scenario`` or, with ``family``, on a new draw of the family at every reset.

    ``authority_V`` and ``ref_amplitude`` [m] default to what ``config`` derives from the scenario
    (the voltage authority measured on it, "auto"); a trained run passes the values it recorded."""
    kind = agent_kind(agent)
    overrides = dict(scenario_overrides or {})
    if family is not None:
        env = gym.make("HydroServo-v0", family=family, observation=config.observation, **overrides)
    else:
        env = gym.make("HydroServo-v0", scenario=scenario, observation=config.observation, **overrides)
    sc = env.unwrapped.scenario
    kw: dict[str, Any] = {"ref_filter_hz": config.reference_filter_hz, "error_mean_s": config.error_mean_s,
                          "integral_prior_gain": config.integral_prior_gain,
                          "residual_authority": config.residual_authority,
                          "error_activity_s": config.error_activity_s,
                          "error_activity_window_s": config.error_activity_window_s,
                          "residual_gate": config.residual_gate,
                          "reward_window": config.reward_window, "reward_baseline": config.reward_baseline,
                          "action_penalty": config.action_penalty,
                          "action_rate_penalty": config.action_rate_penalty,
                          "reward_error_scales": config.reward_error_scales,
                          "ref_amplitude": (config.reference_amplitude_error_scales * sc.error_scale
                                            if ref_amplitude is None else ref_amplitude)}
    if isinstance(config, ResidualSACConfig):
        kw["base_controller"] = config.base_controller
    if kind.channel == "voltage":
        kw["authority_factor"] = config.voltage_authority_factor
        if authority_V is not None:
            kw["authority_V"] = authority_V
    return ResidualEnv(env, channel=kind.channel, agent_period=config.agent_period_s, **kw)


def make_training_env(agent: str, scenario: str, config: SACConfig | None = None,
                      scenario_overrides: dict[str, Any] | None = None, family: str | None = None
                      ) -> ResidualEnv:
    """The residual environment of ``agent`` (its channel) in ``scenario`` (or on ``family``, a
    name of hydro_env.families.FAMILY_NAMES, drawn anew at every reset), set up by ``config``
    (default: the agent's defaults)."""
    kind = agent_kind(agent)
    cfg = kind.default_config() if config is None else config
    if family is not None:
        check_choice("family", family, FAMILY_NAMES)
        return residual_env(agent, None, cfg, scenario_overrides, family=family)
    check_choice("scenario", scenario, SCENARIOS)
    return residual_env(agent, scenario, cfg, scenario_overrides)


def resolve_config(config: SACConfig, env: ResidualEnv) -> SACConfig:
    """``config`` with "auto" target entropy replaced by SB3's value, -dim(A): what the model holds."""
    if config.target_entropy == "auto":
        dim = 1
        for n in env.action_space.shape:
            dim *= n
        return config.replace(target_entropy=-float(dim))
    return config


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, tuple | list):
        return [_jsonable(v) for v in value]
    return value


@dataclass(frozen=True)
class RunConfig:
    """What config.json records: the run's arguments, what its environment holds (channel, agent
    period [s], voltage authority [V], reference amplitude [m], observation layout) and the
    hyperparameters its model holds. A run on a family records the family's name in ``family`` and
    its base scenario's in ``scenario``."""

    agent: str
    scenario: str
    timesteps: int
    seed: int
    channel: str
    agent_period_s: float
    authority_V: float
    ref_amplitude_m: float
    observation_fields: tuple[str, ...]
    observation_shape: tuple[int, ...]
    hyperparameters: SACConfig
    scenario_overrides: dict[str, Any] = field(default_factory=dict)
    family: str | None = None
    curriculum: dict[str, Any] | None = None

    @classmethod
    def of(cls, agent: str, scenario: str, timesteps: int, seed: int, env: ResidualEnv,
           config: SACConfig, scenario_overrides: dict[str, Any] | None = None,
           family: str | None = None, curriculum: WideningCurriculum | None = None) -> RunConfig:
        return cls(agent=agent, scenario=scenario, timesteps=int(timesteps), seed=int(seed),
                   channel=env.channel, agent_period_s=env.agent_period, authority_V=env.authority_V,
                   ref_amplitude_m=env.ref_amplitude,
                   observation_fields=env.observation_fields,
                   observation_shape=tuple(env.observation_space.shape), hyperparameters=config,
                   scenario_overrides=_jsonable(dict(scenario_overrides or {})), family=family,
                   curriculum=None if curriculum is None else curriculum.to_dict())

    def _record(self) -> dict[str, Any]:
        """The fields as recorded; the fields added later (``family``, ``curriculum``, the
        hyperparameters of LATER_FIELDS) are left out at the value earlier runs had, so that their
        identity holds."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        for later in ("family", "curriculum"):
            if d[later] is None:
                del d[later]
        d["hyperparameters"] = self.hyperparameters.to_dict(omit=LATER_FIELDS)
        return _jsonable(d)

    def to_dict(self) -> dict[str, Any]:
        return {"format": CONFIG_FORMAT, **self._record(), "identity": self.identity()}

    def identity(self) -> str:
        """SHA-256 over everything but the step budget (a resume may extend it); the observation's
        field names as earlier runs recorded them, so that their identity holds."""
        d = self._record()
        del d["timesteps"]
        d["observation_fields"] = [LEGACY_PREV_ACTION if f == AGENT_PREV_ACTION else f
                                   for f in d["observation_fields"]]
        text = json.dumps(d, sort_keys=True, allow_nan=False)
        return hashlib.sha256(text.encode()).hexdigest()

    def differences(self, other: RunConfig) -> list[str]:
        a, b = self.to_dict(), other.to_dict()
        out = []
        for key in [*a, *(k for k in b if k not in a)]:
            if key in ("identity", "timesteps", "format"):
                continue
            if key == "hyperparameters":
                out += [f"hyperparameters.{k} = {v!r} (the run's: {b[key].get(k)!r})"
                        for k, v in a[key].items() if b[key].get(k) != v]
            elif a.get(key) != b.get(key):
                out.append(f"{key} = {a.get(key)!r} (the run's: {b.get(key)!r})")
        return out

    @classmethod
    def from_dict(cls, d: Any, source: str = "config.json") -> RunConfig:
        """Parse a config.json object; format 1 (before frozen configurations) is converted by the
        rule of ``_convert_format1``. Raises RunFileError naming ``source`` and what is wrong."""
        if not isinstance(d, dict):
            raise RunFileError(f"{source}: a JSON object is wanted, got {type(d).__name__}")
        fmt = d.get("format", 1)
        if fmt not in (1, CONFIG_FORMAT):
            raise RunFileError(f"{source}: format = {fmt!r} is not one of the known formats [1, 2]")
        try:
            if fmt == 1:
                d = _convert_format1(d)
            kind = agent_kind(d["agent"])
            hp = kind.config_class.from_dict(d["hyperparameters"])
            cfg = cls(agent=d["agent"], scenario=d["scenario"], timesteps=int(d["timesteps"]),
                      seed=int(d["seed"]), channel=d["channel"],
                      agent_period_s=float(d["agent_period_s"]), authority_V=float(d["authority_V"]),
                      ref_amplitude_m=float(d["ref_amplitude_m"]),
                      observation_fields=current_observation_fields(d["observation_fields"]),
                      observation_shape=tuple(int(n) for n in d["observation_shape"]),
                      hyperparameters=hp, scenario_overrides=dict(d.get("scenario_overrides") or {}),
                      family=d.get("family"),
                      curriculum=(None if d.get("curriculum") is None
                                  else WideningCurriculum.from_dict(d["curriculum"]).to_dict()))
        except KeyError as e:
            raise RunFileError(f"{source}: the entry {e.args[0]!r} is missing") from None
        except (TypeError, ValueError, AttributeError) as e:
            raise RunFileError(f"{source}: {e}") from None
        if fmt == CONFIG_FORMAT and d.get("identity") != cfg.identity():
            raise RunFileError(f"{source}: its identity {d.get('identity')!r} does not match its "
                               f"content ({cfg.identity()!r}): the file was edited or is damaged")
        return cfg

    @classmethod
    def read(cls, path: str | os.PathLike) -> RunConfig:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise FileNotFoundError(f"{p} is missing: not a training run directory") from None
        except (OSError, UnicodeDecodeError) as e:
            raise RunFileError(f"{p}: cannot be read ({e})") from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise RunFileError(f"{p}: not valid JSON ({e}); the run's configuration is damaged") from None
        return cls.from_dict(data, source=str(p))


def current_observation_fields(fields: Any) -> tuple[str, ...]:
    """A recorded observation layout with the names of today: a second "prev_action" (the agent's
    own previous action, before its rename) is "prev_agent_action"."""
    out = [str(f) for f in fields]
    if out.count(LEGACY_PREV_ACTION) == 2:
        out[len(out) - 1 - out[::-1].index(LEGACY_PREV_ACTION)] = AGENT_PREV_ACTION
    return tuple(out)


def _convert_format1(d: dict[str, Any]) -> dict[str, Any]:
    """Format 1 kept every agent's hyperparameters, nested: {"residual": SB3 keywords, "pure": ...,
    "residual_actor_delay", ...}. Rule: the agent's section ("pure" for "sac", else "residual"),
    ``policy_kwargs.net_arch`` as ``net_arch`` (SB3's added ``use_sde: false`` dropped), the shared
    entries by their new names; a missing target entropy is SB3's "auto", i.e. -1.0 (1-D action)."""
    hp = d["hyperparameters"]
    sac = d["agent"] == "sac"
    section = dict(hp["pure" if sac else "residual"])
    net_arch = section.pop("policy_kwargs")["net_arch"]
    new = {**section, "net_arch": net_arch, "agent_period_s": hp["agent_period_s"],
           "torch_threads": hp["torch_threads"],
           "reference_amplitude_error_scales": hp["reference_amplitude_error_scales"],
           "reference_filter_hz": hp["reference_filter_hz"]}
    new.setdefault("target_entropy", -1.0)
    if new["target_entropy"] == "auto":
        new["target_entropy"] = -1.0
    if not sac:
        new.update(actor_delay=hp["residual_actor_delay"], warmup_noise=hp["residual_warmup_noise"],
                   voltage_authority_factor=hp["voltage_authority_factor"])
    return {**d, "hyperparameters": new}


def check_compatible(config: RunConfig, env: ResidualEnv, scenario: str | None = None,
                     *, allow_scenario_mismatch: bool = False) -> None:
    """Raise ValueError naming what differs between a run's configuration and this environment
    (observation layout and shape, channel, base controller, the error-history feature's time
    constant, scenario or family, agent period)."""
    base = env.base_env
    fam = base.family.name if base.family is not None else None
    hp = config.hyperparameters
    got = {"observation_fields": env.observation_fields,
           "observation_shape": tuple(env.observation_space.shape), "channel": env.channel,
           "error_mean_s": env.error_mean_s, "integral_prior_gain": env.integral_prior_gain,
           "residual_authority": env.residual_authority,
           "error_activity": (env.error_activity_s, env.error_activity_window_s, env.residual_gate),
           "scenario": fam if fam is not None else base.scenario.name}
    want = {"observation_fields": config.observation_fields, "observation_shape": config.observation_shape,
            "channel": config.channel, "error_mean_s": config.hyperparameters.error_mean_s,
            "integral_prior_gain": config.hyperparameters.integral_prior_gain,
            "residual_authority": config.hyperparameters.residual_authority,
            "error_activity": (hp.error_activity_s, hp.error_activity_window_s, hp.residual_gate),
            "scenario": config.family if config.family is not None else config.scenario}
    if config.channel != "none":
        got["base_controller"] = env.base_controller
        want["base_controller"] = getattr(config.hyperparameters, "base_controller", "C1")
    if allow_scenario_mismatch:
        del got["scenario"]
    for key, value in got.items():
        if want[key] != value:
            hint = (" (a deliberate cross-scenario evaluation passes allow_scenario_mismatch=True)"
                    if key == "scenario" else "")
            raise ValueError(f"model was trained with {key} = {want[key]!r}, but this environment "
                             f"has {key} = {value!r}; retrain or load the matching run{hint}")
    if scenario is not None and scenario != config.scenario and not allow_scenario_mismatch:
        raise ValueError(f"model was trained with scenario = {config.scenario!r}, but scenario = "
                         f"{scenario!r} was asked for")
    if not math.isclose(env.agent_period, config.agent_period_s, rel_tol=1e-9):
        raise ValueError(f"model was trained with agent_period_s = {config.agent_period_s!r}, but this "
                         f"environment has agent_period_s = {env.agent_period!r}")


def _load_model(kind: AgentKind, algo: str, path: Path, **kwargs: Any) -> SAC:
    """The model in ``path``, loaded by the class of ``kind`` on backend ``algo``; a model file of
    the other backend is refused with a message instead of SB3's or SBX's unpickling error."""
    try:
        saved = saved_backend(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path} is missing") from None
    except ValueError as e:
        raise RunFileError(f"{path}: damaged or truncated model file ({e})") from None
    if saved != algo:
        raise RunFileError(f"{path} holds a model of backend algo = {saved!r}, but its run is "
                           f"configured for algo = {algo!r}: a model is loaded only by the backend that "
                           "trained it (retrain with the other algo, or load the matching run)")
    cls = kind.model_class(algo)
    try:
        return cls.load(path, **kwargs)
    except (ValueError, KeyError) as e:
        if "observation" in str(e) or "space" in str(e):
            raise  # an environment mismatch, not a damaged file
        raise RunFileError(f"{path}: not a loadable model ({type(e).__name__}: {e})") from None
    except Exception as e:  # zipfile.BadZipFile, EOFError, pickle and torch errors of a damaged file
        raise RunFileError(f"{path}: damaged or truncated model file ({type(e).__name__}: {e})") from None


def _load_buffer(model: SAC, path: Path) -> None:
    try:
        model.load_replay_buffer(path)
    except Exception as e:  # UnpicklingError, EOFError, ... of a truncated file
        raise RunFileError(f"{path}: damaged or truncated replay buffer ({type(e).__name__}: {e})") from None


def _check_model_matches(model: SAC, config: RunConfig, path: Path) -> None:
    ident = getattr(model, "run_identity", None)
    if ident is not None and ident.get("config_hash") != config.identity():
        raise RunFileError(f"{path} belongs to another run (config hash {ident.get('config_hash')!r}, "
                           f"seed {ident.get('seed')!r}) than its folder's config.json "
                           f"({config.identity()!r}, seed {config.seed})")
    if ident is None and getattr(model, "seed", config.seed) != config.seed:
        raise RunFileError(f"{path} was trained with seed {model.seed!r}, config.json says {config.seed}")
    diffs = config_differences(model, config.hyperparameters)
    if diffs:
        raise RunFileError(f"{path}: the model's hyperparameters differ from config.json: "
                           + "; ".join(diffs))


def _load_policy(path: Path, config: RunConfig, env: ResidualEnv) -> SlimModel:
    """The slim policy in ``path``, checked against its run as a full model is (backend, actor's
    layers, observation layout, recorded identity) and against ``env``'s spaces."""
    try:
        model = read_policy(path)
    except PolicyFileError as e:
        raise RunFileError(str(e)) from None
    hp = config.hyperparameters
    arch = list(hp.net_arch if hp.actor_net_arch is None else hp.actor_net_arch)
    if model.backend != hp.algo:
        raise RunFileError(f"{path} holds a policy of backend algo = {model.backend!r}, but its run is "
                           f"configured for algo = {hp.algo!r}")
    if list(model.meta["net_arch"]) != arch:
        raise RunFileError(f"{path}: its actor's layers {model.meta['net_arch']} are not config.json's "
                           f"{arch}")
    if current_observation_fields(model.observation_fields) != tuple(config.observation_fields):
        raise RunFileError(f"{path}: its observation layout {list(model.observation_fields)} is not "
                           f"config.json's {list(config.observation_fields)}")
    ident = model.run_identity
    if ident is not None and ident.get("config_hash") != config.identity():
        raise RunFileError(f"{path} belongs to another run (config hash {ident.get('config_hash')!r}) than "
                           f"its folder's config.json ({config.identity()!r})")
    if ident is None and model.seed is not None and model.seed != config.seed:
        raise RunFileError(f"{path} was trained with seed {model.seed!r}, config.json says {config.seed}")
    for name in ("observation_space", "action_space"):
        if getattr(model, name) != getattr(env, name):
            raise ValueError(f"{path}: its {name} {getattr(model, name)} differs from the environment's "
                             f"{getattr(env, name)}")
    return model


def run_model_file(run_dir: str | os.PathLike) -> str:
    """The model file that is the run's agent: the selected one where the run holds a selection
    record, else the final model; the full model where it exists, else its slim policy
    (agents.policy_file) where that exists (else the full model's name, which the loader reports
    missing)."""
    name = SELECTED_MODEL if read_selection(run_dir) is not None else FINAL_MODEL
    if not (Path(run_dir) / name).is_file() and (Path(run_dir) / slim_name(name)).is_file():
        return slim_name(name)
    return name


def read_selection(run_dir: str | os.PathLike) -> dict[str, Any] | None:
    """The run's selection record, or None if it has none yet."""
    p = Path(run_dir) / SELECTION_FILE
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise RunFileError(f"{p}: damaged selection record, not valid JSON ({e})") from None


def load_run(run_dir: str | os.PathLike, env: ResidualEnv | None = None, *, scenario: str | None = None,
             allow_scenario_mismatch: bool = False, model_file: str = FINAL_MODEL
             ) -> tuple[SAC | SlimModel, RunConfig]:
    """The run's final model (or ``model_file``, a path inside the run folder: a snapshot, or the
    selected model of agents.selection) and configuration. With ``env``, the model is attached to
    it after the checks of ``check_compatible`` (scenario always included unless
    ``allow_scenario_mismatch``); without, to a new environment built from the run's
    configuration. A model of another run is refused (its recorded identity). Where the full model
    file is absent its slim policy (``slim_name(model_file)``, agents.policy_file) is loaded, a
    SlimModel that predicts deterministically only; ``model_file`` may name an ``.npz`` itself."""
    run_dir = Path(run_dir)
    path = run_dir / model_file
    if Path(model_file).is_absolute() or ".." in Path(model_file).parts:
        raise ValueError(f"model_file = {model_file!r}: allowed a path inside the run folder")
    config = RunConfig.read(run_dir / "config.json")
    if path.suffix == ".zip" and not path.is_file() and (run_dir / slim_name(model_file)).is_file():
        path = run_dir / slim_name(model_file)  # the full checkpoint is not kept, its slim policy is
    if not path.is_file():
        slim = f" (nor its slim policy {slim_name(model_file)})" if path.suffix == ".zip" else ""
        raise FileNotFoundError(f"{path} does not exist{slim}")
    if env is None:
        env = make_training_env(config.agent, config.scenario, config.hyperparameters,
                                config.scenario_overrides, family=config.family)
    check_compatible(config, env, scenario, allow_scenario_mismatch=allow_scenario_mismatch)
    if path.suffix == ".npz":
        return _load_policy(path, config, env), config
    model = _load_model(AGENT_KINDS[config.agent], config.hyperparameters.algo, path, env=env)
    _check_model_matches(model, config, path)
    return model, config


def load_agent(run_dir: str | os.PathLike, env: ResidualEnv, scenario: str | None = None, *,
               allow_scenario_mismatch: bool = False) -> SAC:
    """``load_run(run_dir, env, ...)``'s model."""
    return load_run(run_dir, env, scenario=scenario, allow_scenario_mismatch=allow_scenario_mismatch)[0]


def save_model_atomic(model: SAC, path: Path) -> None:
    atomic_write(path, lambda tmp: model.save(tmp))
    # SB3 appends ".zip" when the name lacks it; the temporary name ends in ".tmp"
    if os.path.exists(f"{path}.zip"):
        os.replace(f"{path}.zip", path)


_CKPT = re.compile(r"(model|buffer|checkpoint)_(\d+)\.(zip|pkl|json)")
_SNAPSHOT = re.compile(r"model_(\d+)\.zip")


def _checkpoint_files(directory: Path) -> list[Path]:
    return [f for f in directory.glob("*_*.*") if _CKPT.fullmatch(f.name)] if directory.is_dir() else []


def snapshot_files(run_dir: str | os.PathLike) -> list[tuple[int, Path]]:
    """(step, file) of the models a run kept at its checkpoints (``snapshots/``), by step."""
    d = Path(run_dir) / SNAPSHOT_DIR
    found = [(int(m.group(1)), f) for f in d.glob("model_*.zip") if (m := _SNAPSHOT.fullmatch(f.name))]
    return sorted(found)


def _drop_snapshots_after(run_dir: Path, step: int) -> None:
    for n, f in snapshot_files(run_dir):
        if n > step:
            f.unlink()


class AtomicCheckpoint(BaseCallback):
    """Model, replay buffer and record every ``every`` steps, each written to a temp file then renamed.

    Saved at the end of a rollout, when SB3 has stored the last transition in the buffer (at
    ``on_step`` it has not yet); the gradient step of that iteration follows the save. The record
    (written last) makes the checkpoint count; then every other checkpoint file is deleted.
    """

    def __init__(self, directory: Path, every: int, identity: dict[str, Any], monitor: Monitor,
                 monitor_path: Path, snapshot_dir: Path | None = None) -> None:
        super().__init__()
        self.directory = Path(directory)
        self.snapshot_dir = None if snapshot_dir is None else Path(snapshot_dir)
        self.every = int(every)
        self.identity = dict(identity)
        self.monitor = monitor
        self.monitor_path = Path(monitor_path)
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
            atomic_write(self.directory / f"model_{n}.zip", lambda tmp: self.model.save(tmp))
            # the Monitor flushes each episode's row: the file's length is the log up to step n
            log = self.monitor_path.read_bytes()
            # the digest of the log's rows up to step n: a resume refuses a log edited before it
            record = {**self.identity, "step": n, "monitor_bytes": len(log),
                      "monitor_sha256": hashlib.sha256(log).hexdigest(),
                      "monitor_t_start": self.monitor.t_start}
            if self.snapshot_dir is not None:  # before the record: a counted checkpoint has its snapshot
                self.snapshot_dir.mkdir(parents=True, exist_ok=True)
                src = self.directory / f"model_{n}.zip"
                atomic_write(self.snapshot_dir / f"model_{n}.zip", lambda tmp: shutil.copyfile(src, tmp))
            atomic_write_json(self.directory / f"checkpoint_{n}.json", record)
            keep = {f"buffer_{n}.pkl", f"model_{n}.zip", f"checkpoint_{n}.json"}
            for old in _checkpoint_files(self.directory):  # keep the newest checkpoint only
                if old.name not in keep:
                    old.unlink()


class CurriculumCallback(BaseCallback):
    """Keeps the training environment's family at ``curriculum``'s width for the current step (the
    environment draws from it at its next reset)."""

    def __init__(self, env: ResidualEnv, family: str, curriculum: WideningCurriculum) -> None:
        super().__init__()
        self.env = env
        self.full = get_family(family)
        self.curriculum = curriculum
        self.width = curriculum.width_at(0)

    def apply(self, step: int) -> None:
        self.width = self.curriculum.width_at(step)
        self.env.base_env.set_family(self.curriculum.family_at(self.full, step))

    def _on_step(self) -> bool:
        if self.curriculum.width_at(self.num_timesteps) != self.width:
            self.apply(self.num_timesteps)
        return True


def _read_record(path: Path) -> dict[str, Any]:
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise RunFileError(f"{path}: damaged checkpoint record, not valid JSON ({e})") from None
    need = ("config_hash", "seed", "step", "monitor_bytes", "monitor_t_start")
    if not isinstance(rec, dict) or any(k not in rec for k in need):
        raise RunFileError(f"{path}: damaged checkpoint record, the entries {list(need)} are wanted")
    return rec


def checkpoints(directory: Path) -> list[tuple[int, dict[str, Any]]]:
    """Complete checkpoints in ``directory`` (record, model and buffer present): (step, record)."""
    out = []
    for f in Path(directory).glob("checkpoint_*.json"):
        m = _CKPT.fullmatch(f.name)
        if m and (f.with_name(f"model_{m.group(2)}.zip").exists()
                  and f.with_name(f"buffer_{m.group(2)}.pkl").exists()):
            out.append((int(m.group(2)), _read_record(f)))
    return sorted(out, key=lambda x: x[0])


def latest_checkpoint(directory: Path, identity: dict[str, Any] | None = None
                      ) -> tuple[int, Path, Path] | None:
    """(step, model file, buffer file) of the newest complete checkpoint (of ``identity``, if given)."""
    ok = [(n, r) for n, r in checkpoints(directory)
          if identity is None or all(r.get(k) == v for k, v in identity.items())]
    if not ok:
        return None
    n = ok[-1][0]
    return n, Path(directory) / f"model_{n}.zip", Path(directory) / f"buffer_{n}.pkl"


def remove_stale_temporaries(out: Path) -> list[Path]:
    """Temporary files of an interrupted atomic write (``.NAME.XXXX.tmp``, or ``.tmp.zip`` where SB3
    added its suffix) in the run folder and its checkpoints. Call it only under the folder's lock
    (train does): another process's live temporary file would be among them."""
    stale = []
    for d in (out, out / "checkpoints", out / SNAPSHOT_DIR):
        if d.is_dir():
            stale += [f for f in d.iterdir() if f.is_file() and f.name.startswith(".")
                      and (f.name.endswith(".tmp") or f.name.endswith(".tmp.zip"))]
    for f in stale:
        f.unlink()
    return stale


def run_files(out: Path) -> list[str]:
    """The entries of a run that ``out`` holds."""
    return [name for name in RUN_ENTRIES if (out / name).exists()]


def _rollback_monitor(path: Path, record: dict[str, Any]) -> float:
    """Cut monitor.csv back to its length at the checkpoint; return its header's t_start."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise RunFileError(f"{path} is missing, but the checkpoint at step {record['step']} logged "
                           f"{record['monitor_bytes']} bytes of it") from None
    n = int(record["monitor_bytes"])
    if len(data) < n:
        raise RunFileError(f"{path} holds {len(data)} bytes, fewer than the {n} it held at the "
                           f"checkpoint of step {record['step']}: the log is damaged")
    digest = record.get("monitor_sha256")  # absent in the records of earlier runs
    if digest is not None and hashlib.sha256(data[:n]).hexdigest() != digest:
        raise RunFileError(f"{path}: its first {n} bytes are not those the checkpoint of step "
                           f"{record['step']} recorded (sha256): the log was edited or is damaged")
    try:
        header = json.loads(data.split(b"\n", 1)[0][1:])
        t_start = float(header["t_start"])
    except (ValueError, KeyError, TypeError):
        raise RunFileError(f"{path}: its first line is not a Monitor header") from None
    if t_start != record["monitor_t_start"]:
        raise RunFileError(f"{path}: header t_start {t_start!r} is not the checkpoint's "
                           f"{record['monitor_t_start']!r}: the log belongs to another run")
    if len(data) > n:
        atomic_write_text(path, data[:n].decode("utf-8"))
    return t_start


def train(agent: str, scenario: str, timesteps: int, seed: int, out: str | os.PathLike,
          resume: bool = False, checkpoint_every: int = 5_000, tensorboard: bool = False,
          progress_bar: bool = True, stop_at: int | None = None,
          scenario_overrides: dict[str, Any] | None = None, config: SACConfig | None = None,
          overwrite: bool = False, family: str | None = None,
          curriculum: WideningCurriculum | None = None, snapshots: bool = False) -> SAC:
    """Train one agent into the run folder ``out`` (see the module docstring for the folder's
    rules); ``config`` defaults to the agent's defaults. With ``family`` (a name of
    hydro_env.families.FAMILY_NAMES) every episode draws a new scenario (domain randomisation) and
    ``scenario`` must be the family's base scenario or None. ``stop_at`` ends early (as an
    interruption would), for resume tests. ``curriculum`` (with ``family`` only) widens the family
    from near its nominal scenario to the whole of it over training (hydro_env.curriculum).
    ``snapshots`` keeps the model of every checkpoint in ``snapshots/`` (agents.selection chooses
    among them); it does not change the training, so it is not part of the run's identity."""
    kind = agent_kind(agent)
    if curriculum is not None and family is None:
        raise ValueError("curriculum widens a family's ranges: it needs family = NAME")
    if curriculum is not None and not isinstance(curriculum, WideningCurriculum):
        raise TypeError(f"curriculum must be a WideningCurriculum, got {curriculum!r}")
    if family is not None:
        check_choice("family", family, FAMILY_NAMES)
        base_name = get_family(family).base_scenario.name
        if scenario not in (None, base_name):
            raise ValueError(f"scenario = {scenario!r} with family = {family!r}: a family run's scenario "
                             f"is its base, {base_name!r} (or None)")
        scenario = base_name
    check_choice("scenario", scenario, SCENARIOS)
    check_int("timesteps", timesteps, 1, TIMESTEPS_MAX)
    check_int("seed", seed, 0, SEED_MAX)
    check_int("checkpoint_every", checkpoint_every, 0)
    if stop_at is not None:
        check_int("stop_at", stop_at, 1, TIMESTEPS_MAX)
    if resume and overwrite:
        raise ValueError("resume and overwrite exclude each other: resume continues the run in the "
                         "folder, overwrite deletes it")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out = {str(out)!r} is an existing file; a run directory is wanted")
    if (pid := held_by(out)) is not None:  # before the folder's contents are judged: they are changing
        raise FolderLockedError(f"{out} is in use by process {pid} (it holds {out / LOCK_FILE}): wait "
                                "until it ends, or choose another folder")
    if resume and not (out / "config.json").exists():
        raise FileNotFoundError(f"resume: {out} holds no run (no config.json); start the run without "
                                "resume")
    if resume and not (out / FINAL_MODEL).exists() and (out / FINAL_POLICY).exists():
        raise RunFileError(f"resume: {out} holds only the slim policy {FINAL_POLICY}, not the full "
                           f"checkpoint {FINAL_MODEL} that training continues from (its MODELS.sha256 "
                           "names it): restore it, or retrain with --overwrite")
    present = run_files(out) if out.is_dir() and not resume else []
    if present and not overwrite:
        raise FileExistsError(f"{out} holds another run's files {present}: resume it (--resume) or "
                              "delete them (--overwrite)")
    old = RunConfig.read(out / "config.json") if resume else None
    cfg = kind.default_config() if config is None else config
    if type(cfg) is not kind.config_class:
        raise TypeError(f"config for agent {agent!r} must be a {kind.config_class.__name__}, "
                        f"got {type(cfg).__name__}")
    env = make_training_env(agent, scenario, cfg, scenario_overrides, family=family)
    cfg = resolve_config(cfg, env)
    run = RunConfig.of(agent, scenario, timesteps, seed, env, cfg, scenario_overrides, family=family,
                       curriculum=curriculum)
    if old is not None:
        diffs = run.differences(old)
        if diffs:
            raise RunMismatchError(f"resume: this run differs from the one in {out}: " + "; ".join(diffs))
    identity = {"config_hash": run.identity(), "seed": int(seed)}
    # once the settings are valid: the folder is this process's while it trains (a second process is
    # refused with this one's pid); --overwrite deletes the earlier run here, under the lock
    claim = claim_folder(out, TRAIN_JOB, identity, overwrite=overwrite, resume=resume, legacy=RUN_LEGACY,
                         adopt_legacy=True)
    try:
        target = timesteps if stop_at is None else min(stop_at, timesteps)
        final = out / FINAL_MODEL
        tb = str(out / "tb") if tensorboard else None
        ckpt_dir = out / "checkpoints"
        monitor_path = out / "monitor.csv"

        if resume and final.exists():  # before anything is written: a finished run may stay as it is
            done_model = _load_model(kind, cfg.algo, final, env=env, tensorboard_log=tb)
            _check_model_matches(done_model, run, final)
            if done_model.num_timesteps >= target:
                return done_model  # finished: leave model.zip (and the rest) as it is
            if latest_checkpoint(ckpt_dir, identity) is None:  # training on would start from step 0
                raise RunFileError(
                    f"resume: {final} is a finished run of {done_model.num_timesteps} steps and "
                    f"{ckpt_dir} holds no checkpoint of it to continue from, so --timesteps {timesteps} "
                    "would retrain from step 0 and replace it; train into another folder, or "
                    "--overwrite to replace it")
        if old is None or old.timesteps != run.timesteps:
            atomic_write_json(out / "config.json", run.to_dict())  # first write: the folder is this run's
        for f in remove_stale_temporaries(out):
            warnings.warn(f"removed {f}, left by an interrupted write", stacklevel=2)

        found = None
        if resume:
            found = latest_checkpoint(ckpt_dir, identity)
            keep = set() if found is None else {found[1].name, found[2].name,
                                                f"checkpoint_{found[0]}.json"}
            foreign = [f for f in _checkpoint_files(ckpt_dir) if f.name not in keep]
            for f in foreign:
                f.unlink()
            if foreign:
                warnings.warn(f"resume: deleted {len(foreign)} checkpoint file(s) of another run or older "
                              f"than the one resumed, in {ckpt_dir}", stacklevel=2)
        _drop_snapshots_after(out, 0 if found is None else found[0])
        monitored: Monitor | None = None
        # the supervisor in the loop: the buffer holds the agent's own action with the outcome of the
        # action applied (the supervised one), as a supervised evaluation will run it
        learn_env = SupervisedEnv(env, SupervisorConfig()) if cfg.supervisor else env
        try:
            if found is not None:
                step, model_path, buf_path = found
                record = _read_record(ckpt_dir / f"checkpoint_{step}.json")
                t_start = _rollback_monitor(monitor_path, record)
                monitored = Monitor(learn_env, str(monitor_path), override_existing=False)
                monitored.t_start = t_start  # t keeps counting from the header's t_start
                model = _load_model(kind, cfg.algo, model_path, env=monitored, tensorboard_log=tb)
                _check_model_matches(model, run, model_path)
                if model.num_timesteps != step:
                    raise RunFileError(f"{model_path} holds {model.num_timesteps} steps, its record {step}")
                _load_buffer(model, buf_path)
            else:
                if resume and (ckpt_dir.exists() or monitor_path.exists()):
                    warnings.warn(f"resume: no checkpoint of this run in {ckpt_dir}: restarting at step 0",
                                  stacklevel=2)
                monitored = Monitor(learn_env, str(monitor_path), override_existing=True)
                model = make_agent(agent, monitored, seed=seed, config=cfg, tensorboard_log=tb)
                diffs = config_differences(model, cfg)
                if diffs:  # a setting that did not reach the model (the bug of mutable module constants)
                    raise RuntimeError("the model does not hold its configuration: " + "; ".join(diffs))
            model.run_identity = identity  # saved with every checkpoint and the final model
            done = model.num_timesteps
            if target > done:
                for name in (SELECTION_FILE, SELECTED_MODEL, SELECTED_POLICY, FINAL_POLICY):
                    (out / name).unlink(missing_ok=True)
                callbacks: list[BaseCallback] = [AtomicCheckpoint(
                    ckpt_dir, checkpoint_every, identity, monitored, monitor_path,
                    snapshot_dir=out / SNAPSHOT_DIR if snapshots else None)]
                if curriculum is not None:  # the width of this step before learn's first reset
                    widen = CurriculumCallback(env, family, curriculum)
                    widen.apply(done)
                    callbacks.append(widen)
                model.learn(total_timesteps=target - done, reset_num_timesteps=found is None,
                            callback=CallbackList(callbacks), progress_bar=progress_bar)
            if stop_at is None or stop_at >= timesteps:
                save_model_atomic(model, final)
        except BaseException:
            if monitored is not None:  # a refused or interrupted run leaves no open log file behind
                monitored.close()
            raise
        return model
    finally:
        claim.release()
