"""Learning hyperparameters as frozen configurations (SAC from Stable-Baselines3).

One frozen dataclass per kind of model: ``SACConfig`` (pure SAC) and ``ResidualSACConfig`` (the two
C1-residual agents). A configuration is built once, from the defaults below, a file
(``read_hyperparams_file``) and overrides, and then passed explicitly to the model's constructor
(``agents.sac.make_agent``); nothing reads a module-level value later, so nothing can be changed
behind a model's back.

The defaults are sized so that the full benchmark (2 scenarios x 3 learned agents x 5 seeds) fits in
90 minutes of wall time on a 2-core machine: small networks, one gradient step per agent step,
decisions every 10 ms.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from agents.residual import (
    ACTION_PENALTY_MAX,
    RESIDUAL_BASES,
    REWARD_BASELINES,
    REWARD_ERROR_SCALES_RANGE,
    REWARD_WINDOWS,
    check_error_activity,
    check_residual_authority,
    check_residual_gate,
)
from hydro_env.observation import OBSERVATION_LAYOUTS
from hydro_env.validation import check_choice, check_keywords

C = TypeVar("C", bound="SACConfig")

# the SAC backends: Stable-Baselines3 (torch) and SBX (Stable-Baselines-Jax, the extra [jax])
ALGOS = ("sb3", "sbx")


def optional_config(name: str, value: Any, cls: type) -> Any:
    """The settings an option ``name=`` asks for: None for False/None (off), ``cls()`` (the defaults)
    for True, or the ``cls`` instance given; anything else raises TypeError naming the option."""
    if value is None or value is False:
        return None
    if value is True:
        return cls()
    if isinstance(value, cls):
        return value
    raise TypeError(f"{name} = {value!r} is not accepted: True, False or a {cls.__name__}")


def check_int(name: str, value: Any, low: int, high: int | None = None) -> int:
    """``value`` if it is an int (not a bool) in [low, high], else TypeError / ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{name} must be an integer, got {value!r} ({type(value).__name__})")
    if value < low or (high is not None and value > high):
        top = "inf)" if high is None else f"{high}]"
        raise ValueError(f"{name} = {value!r} is outside the allowed range [{low}, {top}")
    return value


def check_real(name: str, value: Any, low: float, high: float, *, low_open: bool = False,
          high_open: bool = False) -> float:
    """``float(value)`` if it is a finite real number in the range, else TypeError / ValueError."""
    # booleans and strings are not numbers, even where float() would take them
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TypeError(f"{name} must be a real number, got {value!r} ({type(value).__name__})")
    x = float(value)
    ok = (math.isfinite(x) and (x > low if low_open else x >= low)
          and (x < high if high_open else x <= high))
    if not ok:
        lb, rb = "(" if low_open else "[", ")" if high_open else "]"
        raise ValueError(f"{name} = {value!r} is outside the allowed range {lb}{low}, {high}{rb}")
    return x


def _auto_or_real(name: str, value: Any, low: float, high: float) -> float | str:
    if isinstance(value, str):
        if value != "auto":
            raise ValueError(f"{name} = {value!r}: accepted are 'auto' or a number in [{low}, {high}]")
        return value
    return check_real(name, value, low, high)


@dataclass(frozen=True)
class SACConfig:
    """Pure SAC (agent ``"sac"``): SAC's settings, its backend (``algo``) and the environment
    settings of a run.

    Units: ``agent_period_s`` in s, ``reference_filter_hz`` in Hz; the rest is dimensionless.
    ``target_entropy = "auto"`` is SB3's -dim(A); a run records the value its model holds (-1.0).
    """

    agent_period_s: float = 0.01   # decision period; C1 and the plant still run at 1 ms
    torch_threads: int = 1         # one thread per training process (two run side by side)
    learning_rate: float = 3e-4
    buffer_size: int = 200_000
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.98            # horizon ~ 50 decisions = 0.5 s, one reference half-period
    train_freq: int = 1            # agent steps between updates
    gradient_steps: int = 1
    ent_coef: float | str = "auto"
    target_entropy: float | str = "auto"
    net_arch: tuple[int, ...] = (64, 64)
    # the actor's hidden layers when they differ from the critics' (net_arch); () = a linear actor,
    # a = tanh(W obs + b); None = net_arch
    actor_net_arch: tuple[int, ...] | None = None
    learning_starts: int = 1_000   # uniform random actions first (residual agents: see below)
    # the reference correction's size in error scales (0.3 mm in example3) and its filter, for every
    # channel (the observation scales d by it): with 1 mm at 5 Hz, random corrections excite C1 into
    # its sampled-data chatter (Az 6.7e-3 m in example3 against 3.8e-5 m at 0.3 mm and 2 Hz, uniform
    # random actions: python -m experiments.studies.probe_residual)
    reference_amplitude_error_scales: float = 3.0
    reference_filter_hz: float = 2.0
    # the observation layout (hydro_env.observation.OBSERVATION_LAYOUTS): "deployable" drops the time
    # and the reference phase, for agents that must generalise beyond one trajectory
    observation: str = "full"
    # the error-history feature (agents.residual.ResidualEnv, ``error_mean_s``): the leaky mean of the
    # observed log-error over this time constant [s], one more observation slot; 0 = none
    error_mean_s: float = 0.0
    # the scripted integral loop as the agent's prior (ResidualEnv, ``integral_prior_gain``): the
    # action applied is clip(a + clip(-k error_mean)); 0 = none
    integral_prior_gain: float = 0.0
    # the learned residual's share of the action range on top of that prior (ResidualEnv,
    # ``residual_authority``): clip(s a + loop); 1 = the whole range
    residual_authority: float = 1.0
    # the error-activity feature (ResidualEnv, ``error_activity_s``, ``error_activity_window_s``): the
    # mean over the window of |the leaky mean of the log-error over error_activity_s| [s]; 0 = none
    error_activity_s: float = 0.0
    error_activity_window_s: float = 1.0
    # the gate on the learned residual (ResidualEnv, ``residual_gate``): [h_lo, h_hi] of the
    # error-activity feature between which the residual's scale goes from 0 to 1; None = no gate
    residual_gate: tuple[float, float] | None = None
    # training rewards (ResidualEnv, ``reward_window``, ``reward_baseline``): "steady" counts only the
    # scenario's steady window (where the suites take Az); "base" subtracts the base controller's
    # reward on a shadow plant with the same draw and noise (the improvement over the base)
    reward_window: str = "episode"
    reward_baseline: str = "none"
    # minus this times |a| per agent step in the training reward (ResidualEnv, ``action_penalty``)
    action_penalty: float = 0.0
    # minus this times |a_k - a_(k-1)| per agent step (ResidualEnv, ``action_rate_penalty``)
    action_rate_penalty: float = 0.0
    # the training reward's error scale in the scenario's error scales (ResidualEnv,
    # ``reward_error_scales``): below 1 the reward is a log-error over the errors that matter
    reward_error_scales: float = 1.0
    # the SAC implementation (ALGOS): "sb3" (torch) or "sbx" (JAX, 2.5-3.4 times the training steps/s
    # on CPU; docs/backends.md)
    algo: str = "sb3"
    # train under the safety supervisor (agents.supervisor, its default settings) in the loop; the run
    # is then evaluated under it by default too (agents.evaluation.RunEvaluator)
    supervisor: bool = False

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        set_("algo", check_choice("algo", self.algo, ALGOS))
        if not isinstance(self.supervisor, bool):
            raise TypeError(f"supervisor must be true or false, got {self.supervisor!r} "
                            f"({type(self.supervisor).__name__})")
        set_("observation", check_choice("observation", self.observation, tuple(OBSERVATION_LAYOUTS)))
        set_("agent_period_s", check_real("agent_period_s", self.agent_period_s, 0.0, 1.0, low_open=True))
        set_("torch_threads", check_int("torch_threads", self.torch_threads, 1, 1024))
        set_("learning_rate", check_real("learning_rate", self.learning_rate, 0.0, 1.0, low_open=True))
        set_("buffer_size", check_int("buffer_size", self.buffer_size, 1, 10**9))
        set_("batch_size", check_int("batch_size", self.batch_size, 1, 10**6))
        set_("tau", check_real("tau", self.tau, 0.0, 1.0, low_open=True))
        set_("gamma", check_real("gamma", self.gamma, 0.0, 1.0, high_open=True))
        set_("train_freq", check_int("train_freq", self.train_freq, 1))
        set_("gradient_steps", check_int("gradient_steps", self.gradient_steps, 1))
        set_("ent_coef", _auto_or_real("ent_coef", self.ent_coef, 1e-12, 1e3))
        set_("target_entropy", _auto_or_real("target_entropy", self.target_entropy, -1e3, 1e3))
        arch = self.net_arch
        if isinstance(arch, str) or not isinstance(arch, tuple | list) or not arch:
            raise TypeError(f"net_arch must be a non-empty list of layer widths, got {arch!r}")
        set_("net_arch", tuple(check_int(f"net_arch[{i}]", w, 1, 65536) for i, w in enumerate(arch)))
        actor = self.actor_net_arch
        if actor is not None:
            if isinstance(actor, str) or not isinstance(actor, tuple | list):
                raise TypeError(f"actor_net_arch must be null or a list of layer widths ([] = a linear "
                                f"actor), got {actor!r}")
            set_("actor_net_arch", tuple(check_int(f"actor_net_arch[{i}]", w, 1, 65536)
                                         for i, w in enumerate(actor)))
        set_("learning_starts", check_int("learning_starts", self.learning_starts, 0))
        set_("reference_amplitude_error_scales",
             check_real("reference_amplitude_error_scales", self.reference_amplitude_error_scales, 0.0,
                   1e3, low_open=True))
        set_("reference_filter_hz", check_real("reference_filter_hz", self.reference_filter_hz, 0.1, 100.0))
        set_("error_mean_s", check_real("error_mean_s", self.error_mean_s, 0.0, 100.0))
        set_("integral_prior_gain", check_real("integral_prior_gain", self.integral_prior_gain, 0.0, 1e4))
        set_("residual_authority",
             check_residual_authority(self.residual_authority, self.integral_prior_gain))
        activity = check_error_activity(self.error_activity_s, self.error_activity_window_s,
                                        self.agent_period_s)
        set_("error_activity_s", activity[0])
        set_("error_activity_window_s", activity[1])
        set_("residual_gate", check_residual_gate(self.residual_gate, self.error_activity_s))
        set_("reward_window", check_choice("reward_window", self.reward_window, REWARD_WINDOWS))
        set_("reward_baseline", check_choice("reward_baseline", self.reward_baseline, REWARD_BASELINES))
        set_("action_penalty", check_real("action_penalty", self.action_penalty, 0.0, ACTION_PENALTY_MAX))
        set_("action_rate_penalty", check_real("action_rate_penalty", self.action_rate_penalty, 0.0,
                                               ACTION_PENALTY_MAX))
        set_("reward_error_scales", check_real("reward_error_scales", self.reward_error_scales,
                                               *REWARD_ERROR_SCALES_RANGE))
        if self.reward_error_scales != 1.0 and self.reward_baseline == "base":
            raise ValueError(f"reward_error_scales = {self.reward_error_scales!r} needs reward_baseline = "
                             "'none' (the base's reward on the shadow plant is not rescaled)")

    def sb3_kwargs(self) -> dict[str, Any]:
        """The keywords of SB3's SAC constructor, each given explicitly."""
        return {"learning_rate": self.learning_rate, "buffer_size": self.buffer_size,
                "batch_size": self.batch_size, "tau": self.tau, "gamma": self.gamma,
                "train_freq": self.train_freq, "gradient_steps": self.gradient_steps,
                "ent_coef": self.ent_coef, "target_entropy": self.target_entropy,
                "learning_starts": self.learning_starts,
                "policy_kwargs": {"net_arch": list(self.net_arch) if self.actor_net_arch is None else
                                  {"pi": list(self.actor_net_arch), "qf": list(self.net_arch)}}}

    def to_dict(self, omit: dict[str, Any] | None = None) -> dict[str, Any]:
        """JSON-ready: every field by name, tuples as lists; a field of ``omit`` is left out where it
        holds the value ``omit`` gives (a record written before the field existed had that value)."""
        d = {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}
        return {k: v for k, v in d.items() if not (omit and k in omit and omit[k] == v)}

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]

    @classmethod
    def from_dict(cls: type[C], values: dict[str, Any], what: str = "hyperparameter") -> C:
        """Defaults overridden by ``values``; an unknown name raises TypeError listing the accepted."""
        if not isinstance(values, dict):
            raise TypeError(f"{what}s must be a mapping of names to values, got {values!r}")
        check_keywords(f"{cls.__name__} {what}", values, cls.field_names())
        return cls(**values)

    def replace(self: C, **overrides: Any) -> C:
        check_keywords(f"{type(self).__name__} hyperparameter", overrides, self.field_names())
        return dataclasses.replace(self, **overrides)


@dataclass(frozen=True)
class ResidualSACConfig(SACConfig):
    """The C1-residual agents (``"sac-residual"``, ``"sac-residual-ref"``): SACConfig plus the
    warm-up noise (std of the Gaussian residual tried during ``learning_starts``, while the base
    controller alone, a = 0 on average, fills the buffer), the critic-only ``actor_delay`` (agent
    steps after the warm-up before the actor moves) and the voltage channel's authority, as a factor
    of C1's own measured mean |u| in the scenario, and the base controller the residual acts on."""

    target_entropy: float | str = -3.0   # below SB3's -dim(A) = -1: less exploration on top of C1
    actor_delay: int = 2_000
    warmup_noise: float = 0.1
    voltage_authority_factor: float = 1.0
    base_controller: str = "C1"          # agents.controller.RESIDUAL_BASES: C1, C1-AW, MPC, MPC-adaptive

    def __post_init__(self) -> None:
        super().__post_init__()
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        set_("base_controller", check_choice("base_controller", self.base_controller, RESIDUAL_BASES))
        set_("actor_delay", check_int("actor_delay", self.actor_delay, 0))
        set_("warmup_noise", check_real("warmup_noise", self.warmup_noise, 0.0, 1.0))
        set_("voltage_authority_factor",
             check_real("voltage_authority_factor", self.voltage_authority_factor, 1e-3, 1e3))


# fields added after runs were committed, with the value those runs had: a configuration at these
# values hashes as before the fields existed (agents.training.RunConfig.identity)
# ("algo" came after the generalisation benchmark's committed spec too: ALGO_LATER; SPEC_LATER are all
# the fields that came after it, left out of experiments.generalization's spec at these values)
ALGO_LATER: dict[str, Any] = {"algo": "sb3"}
SPEC_LATER: dict[str, Any] = {"error_mean_s": 0.0, "integral_prior_gain": 0.0, "reward_window": "episode",
                              "reward_baseline": "none", "actor_net_arch": None, "residual_authority": 1.0,
                              "action_penalty": 0.0, "reward_error_scales": 1.0, "supervisor": False,
                              "error_activity_s": 0.0, "error_activity_window_s": 1.0, "residual_gate": None,
                              "action_rate_penalty": 0.0, **ALGO_LATER}
LATER_FIELDS: dict[str, Any] = {"observation": "full", "base_controller": "C1", **SPEC_LATER}


def read_hyperparams_file(path: str | os.PathLike, accepted_agents: list[str]) -> dict[str, dict]:
    """A hyperparameter file: a JSON object mapping agent names to objects of overrides, e.g.
    ``{"sac-residual-ref": {"learning_rate": 1e-3, "actor_delay": 500}}``. Agents left out keep
    their defaults. Raises ValueError naming the file and what is wrong."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileNotFoundError(f"hyperparameter file {str(p)!r} does not exist") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"hyperparameter file {str(p)!r} is not valid JSON: {e}") from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise ValueError(f"hyperparameter file {str(p)!r} must hold a JSON object mapping agent names "
                         f"{accepted_agents} to objects of overrides, e.g. "
                         '{"sac-residual": {"learning_rate": 0.001}}')
    unknown = sorted(set(data) - set(accepted_agents))
    if unknown:
        raise ValueError(f"hyperparameter file {str(p)!r}: unknown agent(s) {unknown}; accepted: "
                         f"{sorted(accepted_agents)}")
    return data
