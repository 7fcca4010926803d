"""A performance monitor: the learned residual is switched off where it, not the plant, drives the
error up (a Simplex-style fallback on tracking performance, issue 33).

Off its training distribution a residual agent can fall into a limit cycle of its own: its action
chatters between the bounds and the tracking error grows a hundredfold in a fraction of a second,
while the loop beneath it would have held the error where it was (docs/beyond-the-loop.md, "The
performance monitor"). Neither the agent's action nor the error alone tells such a cycle from a
burst the plant causes for every controller: the agent chatters harmlessly on many plants, and all
controllers' errors burst on some. So the monitor asks the plant: it switches the residual off for a
short probe and keeps it off only where the error falls without it.

- The **level** of a run (:func:`error_level`): the largest mean |e_meas| [m] over a window of
  ``window_s`` that its agent, unmonitored, keeps after ``start_s`` on ``draws`` draws of its training
  family (seeds ``seed0``, ``seed0 + 1``, ...: neither the training seeds, the validation draws of
  agents.selection, the guard's envelope draws nor the suites). e_meas = y_meas - yd is the measured
  error (noise included): what a deployed controller has.
- **Armed** (after ``start_s``): at each agent step the mean |e_meas| over the last ``window_s``; when
  it exceeds ``trip`` times the level, a **probe** starts.
- **Probe**: the agent's action is replaced by 0 for ``probe_s`` (on a residual environment a = 0 is
  its base: on the integral prior, the loop alone, bit for bit). At its end the mean |e_meas| over
  the probe's second half is compared with the window's mean that tripped it: below ``keep`` times
  that, the residual stays **off** for the rest of the episode (the error fell without it); otherwise
  the agent acts again and the monitor is re-armed after ``refractory_s``. With ``latch`` there is
  no probe: the residual stays off from the first trip (the plain Simplex switch).

Where the monitor never trips, the agent's very action objects pass: bit for bit the unmonitored
agent. It composes with agents.reference_guard and agents.supervisor: monitor the guarded env
(``MonitoredEnv(GuardedEnv(...))``), so that it reads the agent's own action and the guard and the
supervisor then judge the 0 it may pass. It reads only the measurement and the reference's schedule
(through the environment's measurement), never the true plant.

What it gave: on 32 fresh draws of envelope-ood, none of seven settings left fewer episodes more than
10 % above C1-AW than the reference guard alone: handing the plant back to the loop in the middle of
the agent's cycle does not give the loop's episode (docs/beyond-the-loop.md). It is an option, tested,
not a recommendation.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from agents.hyperparams import check_int, optional_config
from agents.residual import ResidualWrapper
from hydro_env.measurement import M_Y, M_YD
from hydro_env.validation import check_fields, check_range

# per-episode figures of :meth:`MonitoredEnv.episode_stats`, and what a monitored suite row carries
MONITOR_STAT_KEYS = ("monitor_off_fraction", "monitor_probes", "monitor_latched")
# the level's draws: a seed range of its own (the guard's envelope draws start at 80,000)
LEVEL_SEED0 = 81_000


@dataclass(frozen=True)
class MonitorConfig:
    """The monitor's settings (validated once; an error names the field, its value and range).

    window_s [s]: the window of the error's mean; trip: a probe starts when that mean exceeds trip
    times the run's level; probe_s [s]: the residual is off for this long; keep: it stays off when the
    probe's second half has a mean |e_meas| below keep times the tripping window's; refractory_s [s]:
    no trip for this long after a probe that gave the agent back; start_s [s]: not armed before (the
    start transient); latch: no probe, the residual stays off from the first trip; draws, seed0: the
    training-family draws the level is measured on; period_s: the agent period [s]."""

    window_s: float = 0.2
    trip: float = 3.0
    probe_s: float = 0.3
    keep: float = 0.5
    refractory_s: float = 1.0
    start_s: float = 2.0
    latch: bool = False
    draws: int = 32
    seed0: int = LEVEL_SEED0
    period_s: float = 0.01

    def __post_init__(self) -> None:
        check_fields(self)
        check_range("period_s", self.period_s, 1e-4, 1.0)
        check_range("window_s", self.window_s, self.period_s, 60.0)
        check_range("trip", self.trip, 1.0, 1e6)
        check_range("probe_s", self.probe_s, 2 * self.period_s, 60.0)
        check_range("keep", self.keep, 0.0, 1.0, low_open=True)
        check_range("refractory_s", self.refractory_s, 0.0, 3600.0)
        check_range("start_s", self.start_s, 0.0, 3600.0)
        check_int("draws", self.draws, 1, 10_000)
        check_int("seed0", self.seed0, 0, 2**62)

    def steps(self, seconds: float) -> int:
        """``seconds`` in agent steps (at least 1)."""
        return max(int(round(seconds / self.period_s)), 1)


def monitor_config(monitor: bool | MonitorConfig | None) -> MonitorConfig | None:
    """None or False: no monitor; True: the default settings; a MonitorConfig as it is."""
    return optional_config("monitor", monitor, MonitorConfig)


@dataclass(frozen=True)
class ErrorLevel:
    """A run's level [m] (:func:`error_level`) and what it was measured on."""

    level_m: float
    family: str
    config: MonitorConfig


def measured_error(env: gym.Env) -> float:
    """e_meas = y_meas - yd [m] of a residual env's (or wrapper's) current measurement."""
    m = env.base_env.measurement
    return float(m[M_Y] - m[M_YD])


def window_peak(abs_e: np.ndarray, t: np.ndarray, config: MonitorConfig) -> float:
    """The largest mean of ``abs_e`` over ``window_s`` windows ending at agent steps with t >=
    start_s (t [s] of each sample); 0 when there is none."""
    n = config.steps(config.window_s)
    if len(abs_e) < n:
        return 0.0
    c = np.concatenate([[0.0], np.cumsum(abs_e)])
    means = (c[n:] - c[:-n]) / n
    ends = t[n - 1:]
    kept = means[ends >= config.start_s - 1e-12]
    return float(kept.max()) if len(kept) else 0.0


def error_level(make_env: Callable[[Any], gym.Env], act: Callable[[np.ndarray], Any], family: str,
                config: MonitorConfig) -> ErrorLevel:
    """A run's level: ``make_env(scenario)`` its residual env on a scenario, ``act`` its agent; the
    largest :func:`window_peak` of |e_meas| over ``config.draws`` draws of ``family``, each episode
    seeded by its draw's seed."""
    from hydro_env.families import draw_scenario

    peak = 0.0
    for i in range(config.draws):
        seed = config.seed0 + i
        env = make_env(draw_scenario(family, seed))
        try:
            obs, _ = env.reset(seed=seed)
            errs, ts = [], []
            done = False
            while not done:
                obs, _, term, trunc, info = env.step(act(obs))
                done = term or trunc
                errs.append(abs(measured_error(env)))
                ts.append(float(info["t"]))
        finally:
            env.close()
        peak = max(peak, window_peak(np.asarray(errs), np.asarray(ts), config))
    if not peak > 0.0 or not math.isfinite(peak):
        raise ValueError(f"the error level measured on {family!r} is {peak!r} m: no window after start_s = "
                         f"{config.start_s} s (is the episode shorter?)")
    return ErrorLevel(peak, family, config)


ARMED, PROBE, OFF = "armed", "probe", "off"


class MonitorState:
    """The monitor's decision (module docstring) on the measured error alone, one agent step at a
    time: :meth:`update` takes the step's |e_meas| [m] and its end time [s] and returns whether the
    agent acts at the next step. ``state`` is "armed", "probe" or "off"."""

    def __init__(self, level: ErrorLevel) -> None:
        cfg = level.config
        self.level = level
        self._n_w, self._n_p = cfg.steps(cfg.window_s), cfg.steps(cfg.probe_s)
        self.state = ARMED
        self._errs: list[float] = []
        self._probe_k = 0
        self._before = 0.0
        self._armed_at = cfg.start_s
        self.probes = 0

    def update(self, abs_e: float, t: float) -> bool:
        cfg = self.level.config
        self._errs.append(abs_e)
        if self.state == ARMED:
            if t >= self._armed_at - 1e-12 and len(self._errs) >= self._n_w:
                mean = math.fsum(self._errs[-self._n_w:]) / self._n_w
                if mean > cfg.trip * self.level.level_m:
                    self.probes += 1
                    self.state, self._probe_k, self._before = (OFF if cfg.latch else PROBE), 0, mean
        elif self.state == PROBE:
            self._probe_k += 1
            if self._probe_k >= self._n_p:
                half = max(self._n_p // 2, 1)
                if math.fsum(self._errs[-half:]) / half < cfg.keep * self._before:
                    self.state = OFF
                else:
                    self.state, self._armed_at = ARMED, t + cfg.refractory_s
        keep = max(self._n_w, self._n_p)
        if len(self._errs) > 4 * keep:  # only the last windows are ever read
            del self._errs[:-keep]
        return self.state == ARMED


class MonitoredEnv(ResidualWrapper):
    """A residual environment (or a guard's or supervisor's wrapper of one) under the performance
    monitor (module docstring; the decision is :class:`MonitorState`'s). ``acting``: whether the
    agent's next action passes (else 0 does). :meth:`episode_stats` gives the fraction of the
    episode's agent steps with the residual off (probes included), the number of probes (trips) and
    whether the residual was latched off."""

    def __init__(self, env: gym.Env, level: ErrorLevel) -> None:
        super().__init__(env)
        if abs(self.residual.agent_period - level.config.period_s) > 1e-12:
            raise ValueError(f"the monitor's period_s = {level.config.period_s} s is not the env's agent "
                             f"period {self.residual.agent_period} s")
        self.level = level
        self.monitor = MonitorState(level)
        self.acting, self._steps, self._off = True, 0, 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.monitor = MonitorState(self.level)
        self.acting, self._steps, self._off = True, 0, 0
        return obs, info

    def step(self, action: Any):
        if not self.acting:  # a = 0: the residual env's base (the loop on the integral prior)
            action = np.zeros(self.action_space.shape, dtype=self.action_space.dtype)
            self._off += 1
        out = self.env.step(action)
        self._steps += 1
        self.acting = self.monitor.update(abs(measured_error(self)), self.base_env.time)
        return out

    def episode_stats(self) -> dict[str, float]:
        """The fraction of agent steps with the residual off, the trips, and 1.0 if latched off."""
        return dict(zip(MONITOR_STAT_KEYS, (self._off / self._steps if self._steps else 0.0,
                                            float(self.monitor.probes), float(self.monitor.state == OFF))))
