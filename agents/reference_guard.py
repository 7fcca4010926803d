"""A reference-envelope guard: the learned residual acts only on references like those it trained on.

A residual agent learns its correction on its training family's references; on references faster
or larger than those, its inputs (the reference's velocity and acceleration) leave the range it was
trained on and the correction it extrapolates can cost more than the loop beneath it
(docs/beyond-the-loop.md, issue 33). The guard keeps the agent where its training holds:

- The **rates** of a reference at time t: the RMS of dyd and of d2yd/dt2 over the preview window
  [t, t + ``window_s``), sampled every agent period (:func:`reference_rates`). A servo's reference
  is planned ahead, so the guard, like MPC's preview and the safety supervisor, reads its schedule;
  it never reads the plant, the measurement or the agent.
- The **envelope** of a family (:func:`training_envelope`): the largest of each rate over every
  agent step of ``draws`` draws of the family (seeds ``seed0``, ``seed0 + 1``, ...; neither the
  training seeds, the validation draws of agents.selection nor the suites). It is measured from the
  family alone, before any agent is scored: no figure of a suite enters it.
- The **weight** at each agent step: w = min over the two rates of clip(((1 + fade) L - x) / (fade
  L), 0, 1), L the envelope's figure: 1 inside the envelope, falling linearly to 0 at ``1 + fade``
  times it. :class:`GuardedEnv` passes w a for the agent's action a. Where w = 1 the very action
  object passes (bit for bit); where w = 0 the agent's action is 0, which on a residual environment
  gives its base (on the integral prior, the loop) bit for bit.
- With ``latch``, the weight never rises again within an episode (w_k = min over j <= k of the
  weights above): once the reference has left the envelope, the loop keeps the rest of the episode.
  The agent then never acts with partial authority after a fade, nor re-enters from the loop's state,
  two regimes it never trained in.

The guard composes with agents.supervisor: guard the supervised env (``GuardedEnv(SupervisedEnv(
...))``), so that the supervisor judges the action that would be applied.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from agents.hyperparams import check_int, optional_config
from agents.residual import ResidualWrapper, scaled_action
from hydro_env.reference import Reference, reference_from_dict, reference_grid
from hydro_env.validation import check_fields, check_range

# per-episode figures of :meth:`GuardedEnv.episode_stats`, and what a guarded suite row carries
GUARD_STAT_KEYS = ("guard_weight_mean", "guard_rate")
# the envelope's draws: a seed range of its own (selection's validation draws start at 40,000, the
# integral loop's tuning draws at 30,000)
ENVELOPE_SEED0 = 80_000


@dataclass(frozen=True)
class GuardConfig:
    """The guard's settings (validated once; an error names the field, its value and range).

    window_s: the preview window [s] the rates are taken over; fade: the weight falls from 1 at the
    envelope to 0 at (1 + fade) times it; draws, seed0: the family draws the envelope is measured
    on; period_s: the sampling period [s] of the rates (the agent period); latch: the weight never
    rises again within an episode."""

    window_s: float = 1.0
    fade: float = 0.25
    draws: int = 1000
    seed0: int = ENVELOPE_SEED0
    period_s: float = 0.01
    latch: bool = False

    def __post_init__(self) -> None:
        check_fields(self)
        check_range("window_s", self.window_s, 1e-3, 60.0)
        check_range("fade", self.fade, 0.0, 10.0, low_open=True)
        check_int("draws", self.draws, 1, 100_000)
        check_int("seed0", self.seed0, 0, 2**62)
        check_range("period_s", self.period_s, 1e-4, 1.0)
        if self.window_s < self.period_s:
            raise ValueError(f"window_s = {self.window_s!r} s is outside the allowed range [period_s = "
                             f"{self.period_s}, 60] s")


def guard_config(guard: bool | GuardConfig | None) -> GuardConfig | None:
    """None or False: no guard; True: the default settings; a GuardConfig as it is."""
    return optional_config("guard", guard, GuardConfig)


@dataclass(frozen=True)
class ReferenceEnvelope:
    """The largest preview-window RMS of the reference's velocity [m/s] and acceleration [m/s^2]
    over a family's draws (:func:`training_envelope`), with what it was measured on."""

    velocity_rms_mps: float
    acceleration_rms_mps2: float
    family: str
    config: GuardConfig

    def limits(self) -> np.ndarray:
        return np.array([self.velocity_rms_mps, self.acceleration_rms_mps2])

    def to_dict(self) -> dict[str, Any]:
        return {"velocity_rms_mps": self.velocity_rms_mps,
                "acceleration_rms_mps2": self.acceleration_rms_mps2, "family": self.family,
                "config": asdict(self.config)}


def reference_rates(ref: Reference, duration_s: float, config: GuardConfig) -> np.ndarray:
    """(steps, 2): at each agent step k (t = k period_s, 0 <= t < duration_s), the RMS of dyd [m/s] and
    of d2yd/dt2 [m/s^2] over the n = round(window_s / period_s) samples t, t + period_s, ..., of the
    preview window (past the episode's end the reference's own continuation)."""
    p = config.period_s
    steps = int(math.ceil(duration_s / p - 1e-9))
    n = max(int(round(config.window_s / p)), 1)
    grid = np.empty((steps + n, 3))
    reference_grid(ref.to_array(), np.arange(steps + n) * p, grid)
    rates = np.empty((steps, 2))
    for j, col in enumerate((1, 2)):
        c = np.concatenate([[0.0], np.cumsum(grid[:, col] ** 2)])
        rates[:, j] = np.sqrt(np.maximum(c[n:n + steps] - c[:steps], 0.0) / n)
    return rates


def guard_weights(rates: np.ndarray, envelope: ReferenceEnvelope) -> np.ndarray:
    """The weight w of each agent step (module docstring) from its rates (:func:`reference_rates`)."""
    lim = envelope.limits()
    f = envelope.config.fade
    w = np.clip(((1.0 + f) * lim - rates) / (f * lim), 0.0, 1.0).min(axis=1)
    return np.minimum.accumulate(w) if envelope.config.latch else w


@functools.lru_cache(maxsize=16)
def training_envelope(family: str, config: GuardConfig = GuardConfig()) -> ReferenceEnvelope:
    """The envelope of ``family`` (agents'/hydro_env's family names): the largest of each rate over
    every agent step of ``config.draws`` draws (seeds seed0, seed0 + 1, ...), each over its base
    scenario's duration. Deterministic; cached per process."""
    from hydro_env.families import get_family

    fam = get_family(family)
    duration = fam.base_scenario.duration
    peak = np.zeros(2)
    for s in range(config.draws):
        draw = fam.draw(np.random.default_rng(config.seed0 + s))
        dur = float(draw["overrides"].get("duration", duration))
        rates = reference_rates(reference_from_dict(draw["reference"]), dur, config)
        peak = np.maximum(peak, rates.max(axis=0))
    return ReferenceEnvelope(float(peak[0]), float(peak[1]), family, config)


class GuardedEnv(ResidualWrapper):
    """A residual environment (or the safety supervisor's wrapper of one) whose agent's action is
    scaled by the guard's weight w (module docstring) at each agent step. ``last_weight`` is the w
    of the last step; :meth:`episode_stats` gives the episode's mean w and the fraction of its steps
    with w < 1."""

    def __init__(self, env: gym.Env, envelope: ReferenceEnvelope) -> None:
        super().__init__(env)
        if abs(self.residual.agent_period - envelope.config.period_s) > 1e-12:
            raise ValueError(f"the guard's period_s = {envelope.config.period_s} s is not the env's agent "
                             f"period {self.residual.agent_period} s")
        self.envelope = envelope
        self._w = np.ones(0)
        self._k = 0
        self.last_weight = 1.0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        sc = self.residual.base_env.scenario  # a family env draws its scenario at reset
        rates = reference_rates(sc.reference, sc.duration, self.envelope.config)
        self._w = guard_weights(rates, self.envelope)
        self._k = 0
        self.last_weight = 1.0
        return obs, info

    def step(self, action: Any):
        # the agent step from the env's clock (control periods done / periods per agent step)
        k = self.residual.base_env.step_index // self.residual.hold
        w = float(self._w[min(k, len(self._w) - 1)]) if len(self._w) else 1.0
        if w < 1.0:
            action = scaled_action(action, w)
        self._k = k + 1
        self.last_weight = w
        return self.env.step(action)

    def episode_stats(self) -> dict[str, float]:
        """The mean w over the episode's agent steps so far, and the fraction of them with w < 1."""
        w = self._w[:self._k]
        return dict(zip(GUARD_STAT_KEYS, (float(w.mean()) if len(w) else 1.0,
                                          float(np.mean(w < 1.0)) if len(w) else 0.0)))
