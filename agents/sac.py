"""SAC agents: a residual SAC whose untrained deterministic policy is exactly the base controller,
and plain SAC, on two backends: Stable-Baselines3 (torch, ``algo="sb3"``, the default) and SBX
(Stable-Baselines-Jax, ``algo="sbx"``, the optional extra ``[jax]``; see ``agents.sbx_sac``).

The residual agents differ from SAC in three documented ways, the same on both backends:
- the actor's mean layer starts at zero, so the deterministic action is tanh(0) = 0 (C1 exactly);
- during ``learning_starts`` it acts with a = N(0, warmup_noise) around the base controller instead
  of uniform random actions (which would swamp C1 with full-authority noise);
- the actor's learning rate is 0 at every update made while ``num_timesteps < learning_starts +
  actor_delay`` (with one update per step from step ``learning_starts + 1`` on, that is the first
  ``actor_delay - 1`` updates): the critic is trained on base-controller data before the policy
  moves.

``AGENT_KINDS`` is the one agent registry (name, display name, channel, model class per backend and
configuration class); ``make_agent`` passes every setting of a frozen configuration
(``agents.hyperparams``) to the model's constructor, and ``config_differences`` reads back what a
model holds. A saved model's backend is read from its file (``saved_backend``), so that a model is
never loaded by the other backend.
"""

from __future__ import annotations

import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.base_class import BaseAlgorithm

from agents.hyperparams import ALGOS, ResidualSACConfig, SACConfig
from agents.residual_departures import ResidualDepartures as ResidualDepartures  # re-exported
from hydro_env.validation import check_choice


def zero_last_layer(model: SAC) -> None:
    """Zero the actor's mean head so that the deterministic action is exactly 0."""
    with torch.no_grad():
        model.actor.mu.weight.zero_()
        model.actor.mu.bias.zero_()


class ResidualSAC(ResidualDepartures, SAC):
    # defaults only for SB3's ``load``, which rebuilds the model bare and then restores the saved
    # attributes; make_agent always passes both from the run's configuration
    def __init__(self, *args: Any, warmup_noise: float = ResidualSACConfig.warmup_noise,
                 actor_delay: int = ResidualSACConfig.actor_delay, **kwargs: Any) -> None:
        self._set_departures(warmup_noise, actor_delay)
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        zero_last_layer(self)

    def _update_learning_rate(self, optimizers: Any) -> None:
        super()._update_learning_rate(optimizers)
        if self.actor_frozen():
            for group in self.actor.optimizer.param_groups:
                group["lr"] = 0.0


def saved_backend(path: str | Path) -> str:
    """The backend ("sb3" or "sbx") of a model file saved by ``model.save``: SB3 stores the torch
    policy's weights as ``policy.pth``, SBX pickles its JAX policy into ``data`` and has none.
    Raises FileNotFoundError for a missing file, ValueError for one that is not a saved model."""
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
    except FileNotFoundError:
        raise
    except (zipfile.BadZipFile, OSError) as e:
        raise ValueError(f"{path}: not a saved model ({type(e).__name__}: {e})") from None
    if "data" not in names:
        raise ValueError(f"{path}: not a saved model (no 'data' entry)")
    return "sb3" if "policy.pth" in names else "sbx"


def model_backend(model: BaseAlgorithm) -> str:
    """The backend ("sb3" or "sbx") of a model object, from its class's ancestry (without importing
    SBX)."""
    return "sbx" if any(c.__module__.startswith("sbx.") for c in type(model).__mro__) else "sb3"


@dataclass(frozen=True)
class AgentKind:
    """One learned agent: its CLI name, its name in result tables, the residual channel it acts on
    (``agents.residual.CHANNELS``), whether it is a residual agent (ResidualSAC on either backend)
    and its configuration class."""

    name: str
    display_name: str
    channel: str
    residual: bool
    config_class: type[SACConfig]

    def default_config(self) -> SACConfig:
        return self.config_class()

    def model_class(self, algo: str = "sb3") -> type[BaseAlgorithm]:
        """The model class on backend ``algo`` (``agents.hyperparams.ALGOS``); "sbx" imports JAX."""
        check_choice("algo", algo, ALGOS)
        if algo == "sb3":
            return ResidualSAC if self.residual else SAC
        from agents.sbx_sac import sbx_classes

        plain, residual = sbx_classes()
        return residual if self.residual else plain


# the agent registry: adding an agent means one entry here (training, evaluation and the benchmark
# read every name, channel and class from it)
AGENT_KINDS: dict[str, AgentKind] = {k.name: k for k in (
    AgentKind("sac-residual", "SAC-residual", "voltage", True, ResidualSACConfig),
    AgentKind("sac-residual-ref", "SAC-residual-ref", "reference", True, ResidualSACConfig),
    AgentKind("sac", "SAC", "none", False, SACConfig),
)}


def agent_kind(name: str) -> AgentKind:
    return AGENT_KINDS[check_choice("agent", name, AGENT_KINDS)]


def agent_config(agent: str, sections: dict[str, dict[str, Any]] | None = None,
                 overrides: dict[str, Any] | None = None) -> SACConfig:
    """The agent's configuration: its defaults, then its section of a hyperparameter file
    (``hyperparams.read_hyperparams_file``), then ``overrides``."""
    kind = agent_kind(agent)
    values = {**(sections or {}).get(agent, {}), **(overrides or {})}
    return kind.config_class.from_dict(values)


def loop_config(base: str, tau_s: float, filter_hz: float, **overrides: Any) -> SACConfig:
    """The reference residual's environment that the scripted integral loop (agents.integral_action)
    runs on: the deployable observation, base controller ``base``, the error-history feature over
    ``tau_s`` [s] and the correction's filter at ``filter_hz`` [Hz]; ``overrides`` add to it."""
    return agent_config("sac-residual-ref", overrides={
        "observation": "deployable", "base_controller": base, "error_mean_s": tau_s,
        "reference_filter_hz": filter_hz, **overrides})


def make_agent(kind: str, env: gym.Env, seed: int, config: SACConfig | None = None,
               tensorboard_log: str | None = None, verbose: int = 0) -> BaseAlgorithm:
    """A new model of agent ``kind`` (see AGENT_KINDS) on the backend ``config.algo``, with every
    setting of ``config`` (default: the kind's defaults) passed to its constructor."""
    k = agent_kind(kind)
    cfg = k.default_config() if config is None else config
    if type(cfg) is not k.config_class:
        raise TypeError(f"config for agent {kind!r} must be a {k.config_class.__name__}, "
                        f"got {type(cfg).__name__}")
    torch.set_num_threads(cfg.torch_threads)  # SBX too samples its replay buffer through torch
    extra: dict[str, Any] = {}
    if isinstance(cfg, ResidualSACConfig):
        extra = {"actor_delay": cfg.actor_delay, "warmup_noise": cfg.warmup_noise}
    cls = k.model_class(cfg.algo)
    return cls("MlpPolicy", env, seed=seed, verbose=verbose, tensorboard_log=tensorboard_log,
               **cfg.sb3_kwargs(), **extra)


def _held_ent_coef(model: BaseAlgorithm) -> Any:
    # SBX keeps the setting in ent_coef_init (its ent_coef is the coefficient's flax module)
    return model.ent_coef_init if hasattr(model, "ent_coef_init") else model.ent_coef


def held_arch(model: BaseAlgorithm) -> tuple[tuple[int, ...] | None, tuple[int, ...]]:
    """(actor_net_arch, net_arch) as a model holds them: a list is both (the actor's is None)."""
    arch = model.policy_kwargs["net_arch"]
    if isinstance(arch, dict):
        return tuple(arch["pi"]), tuple(arch["qf"])
    return None, tuple(arch)


# each model-held hyperparameter and how to read it from a model (the others are the environment's)
MODEL_HELD: dict[str, Callable[[Any], Any]] = {
    "algo": model_backend,
    "learning_rate": lambda m: m.learning_rate,
    "buffer_size": lambda m: m.buffer_size,
    "batch_size": lambda m: m.batch_size,
    "tau": lambda m: m.tau,
    "gamma": lambda m: m.gamma,
    "train_freq": lambda m: m.train_freq.frequency,
    "gradient_steps": lambda m: m.gradient_steps,
    "ent_coef": _held_ent_coef,
    "target_entropy": lambda m: float(m.target_entropy),
    "net_arch": lambda m: held_arch(m)[1],
    "actor_net_arch": lambda m: held_arch(m)[0],
    "learning_starts": lambda m: m.learning_starts,
    "actor_delay": lambda m: m.actor_delay,
    "warmup_noise": lambda m: m.warmup_noise,
}


def held_config(model: BaseAlgorithm, config: SACConfig) -> SACConfig:
    """``config`` with every model-held field replaced by the value ``model`` holds (so that a
    run records what its model uses, "auto" target entropy resolved to SB3's number)."""
    names = set(config.field_names())
    return config.replace(**{k: get(model) for k, get in MODEL_HELD.items() if k in names})


def config_differences(model: BaseAlgorithm, config: SACConfig) -> list[str]:
    """Model-held fields whose value in ``model`` differs from ``config``, as 'name: a != b'."""
    held = held_config(model, config)
    out = []
    for name in config.field_names():
        want, got = getattr(config, name), getattr(held, name)
        if name == "target_entropy" and want == "auto":
            want = -float(np.prod(model.action_space.shape))  # SB3's rule for "auto"
        if want != got:
            out.append(f"{name}: {want!r} in the configuration, {got!r} held by the model")
    return out
