"""Iterative learning control (ILC): the classical anchor for a trajectory that is repeated.

A Q-filtered PD-type ILC that corrects the *reference* a base controller (C1 or C1-AW, from
:func:`agents.controller.make_controller`) tracks, over repeated episodes (iterations) of one
scenario. Iteration 0 is the base controller alone (correction d = 0). After episode k, with the
true tracking error e_k(t) = y - yd (``info["error"]``) on the control grid t = j dt,

    d_{k+1}(t) = clip( Q[ d_k(t) - kp e_k(t + shift) - kd de_k/dt(t + shift) ] )

so that y below yd (e < 0) raises the reference. Q is a zero-phase Butterworth low-pass (order
:data:`Q_ORDER`, ``scipy.signal.butter`` + ``filtfilt``, cutoff ``q_cutoff_hz``; the signal is
extended oddly over three periods of the cutoff at each end). The shift is ILC's usual time advance
(``shift_s``, rounded to control periods; past the episode's end the last error is held); de/dt is
``np.gradient`` of the error. Periods an episode did not reach (it left the bounds) learn nothing.
The clip keeps yd + d at least ``bound_margin`` (F1 + F2) inside the bounds -F1 < y < F2 at every
period, as the reference channel of agents.residual does. The base controller reads yd + d,
dyd/dt + dd/dt and d2yd/dt2 + d2d/dt2, with dd/dt and d2d/dt2 from the clipped d array by
``np.gradient`` twice (:func:`correction_rates`); a last guard clips d against the live
measurement's bounds (inactive up to rounding).

**ILC needs the same trajectory repeated**: the same reference, bounds and plant from the same
initial state every episode; only the sensor noise differs (``seeds[k]``, as on a real rig). It
cannot apply to one-shot conditions (a reference, plant or disturbance drawn anew per episode, a
scenario family): there is nothing to learn from. :func:`run_ilc` takes one fixed Scenario and has
no one-shot mode; a benchmark of one-shot conditions must report ILC as not applicable.

Defaults (:class:`ILCConfig`): tuned on the full ``mismatch`` and ``example3`` scenarios with C1
and C1-AW, 10 iterations, noise seeds 30_000 + k (evaluation default: 20_000 + k). Grid: kp in
{0.3, 0.5, 0.8, 1.0} x q_cutoff_hz in {5, 10, 20, 40} x shift_s in {0, 2, 5, 10} ms (kd = 0), then
kd in {0, 1, 3} ms x kp in {0.5, 0.8} x q_cutoff_hz in {10, 15}. Score: iteration-10 Az / iteration-0
Az summed over the four cases. Findings: C1 (the paper's, not C1-AW) on ``mismatch`` already
chatters against the saturation late in the episode, and a correction with content above ~15 Hz
tips it into divergence (Az above iteration 0's at some iteration: q_cutoff_hz = 40 in 16 of 16
settings, 20 in 12 of 16, 15 in 1 of 6, 10 in 0 of 22, 5 in 0 of 16); the shift (0-10 ms) and
kd (0-3 ms) changed the score by < 6 %. Kept: q_cutoff_hz = 10 (a margin from the divergence),
kp = 0.8 (score within 7 % of the best, at its floor by iteration 3 instead of 5 for kp = 0.5),
kd = 0, shift_s = 5 ms. On the tuning seeds, iteration 0 -> 10: mismatch C1 98.6 -> 13.1 um,
C1-AW 102.9 -> 6.1 um; example3 31.1 -> 3.6 um (both bases).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from scipy.signal import butter, filtfilt

from agents.controller import BASES, make_controller  # BASES: ILC corrects their reference
from hydro_env.measurement import M_DDYD, M_DYD, M_F1, M_F2, M_YD
from hydro_env.metrics import episode_metrics
from hydro_env.scenario import Scenario
from hydro_env.scenarios import make_scenario
from hydro_env.validation import check_choice, check_fields, check_range

Q_ORDER = 2  # the Q filter's Butterworth order (doubled by filtfilt's two passes)
DEFAULT_SEED0 = 20_000  # seeds[k] = DEFAULT_SEED0 + k by default


@dataclass(frozen=True)
class ILCConfig:
    """The learning law's settings.

    kp [1]: proportional learning gain (a negative value is the sign-flipped, divergent update,
    kept only as an ablation); kd [s]: derivative learning gain; q_cutoff_hz [Hz]: the Q filter's
    cutoff (below the control grid's Nyquist frequency, checked when run); shift_s [s]: the time
    advance of the error; bound_margin: the fraction of F1 + F2 that yd + d keeps inside the bounds.
    """

    kp: float = 0.8
    kd: float = 0.0
    q_cutoff_hz: float = 10.0
    shift_s: float = 0.005
    bound_margin: float = 0.05

    def __post_init__(self) -> None:
        check_fields(self)
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        set_("kp", check_range("kp", self.kp, -1e4, 1e4))
        set_("kd", check_range("kd", self.kd, -10.0, 10.0))
        set_("q_cutoff_hz", check_range("q_cutoff_hz", self.q_cutoff_hz, 0.0, 1e4, low_open=True))
        set_("shift_s", check_range("shift_s", self.shift_s, 0.0, 1.0))
        set_("bound_margin", check_range("bound_margin", self.bound_margin, 0.0, 0.45))


def q_filter(cutoff_hz: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The Q filter's (b, a) on the control grid dt [s]; refuses a cutoff at or above Nyquist."""
    nyquist = 0.5 / dt
    check_range("q_cutoff_hz", cutoff_hz, 0.0, nyquist, low_open=True, high_open=True)
    b, a = butter(Q_ORDER, cutoff_hz / nyquist)
    return b, a


def correction_band(scenario: Scenario, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) per control period k (t = k dt): the d that keep yd + d at least ``margin`` (F1 + F2)
    inside -F1 < y < F2."""
    dt, n = scenario.control_period, scenario.n_steps
    lo, hi = np.empty(n), np.empty(n)
    for k in range(n):
        t = k * dt
        yd = scenario.reference(t)[0]
        f1, _, f2, _ = scenario.bounds(t)
        m = margin * (f1 + f2)
        lo[k], hi[k] = -f1 + m - yd, f2 - m - yd
    return lo, hi


def correction_rates(d: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """dd/dt and d2d/dt2 of the correction array (np.gradient twice: second order inside, first
    order at the ends)."""
    dd = np.gradient(d, dt)
    return dd, np.gradient(dd, dt)


def ilc_update(d: np.ndarray, e_grid: np.ndarray, dt: float, config: ILCConfig,
               band: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """The next correction from this one (d[k] at t = k dt, n periods) and this episode's true error
    ``e_grid`` (n + 1 samples, e at t = k dt for k = 0..n): clip(Q[d - kp e(t+s) - kd de/dt(t+s)])."""
    n = d.size
    if e_grid.shape != (n + 1,):
        raise ValueError(f"e_grid has shape {e_grid.shape}; ({n + 1},) is wanted (k = 0..n)")
    s = int(round(config.shift_s / dt))
    idx = np.minimum(np.arange(n) + s, n)
    de = np.gradient(e_grid, dt)
    raw = d - config.kp * e_grid[idx] - config.kd * de[idx]
    b, a = q_filter(config.q_cutoff_hz, dt)
    # odd extension over three periods of the cutoff: the filter's edge transient dies in the pad
    pad = min(n - 1, max(3 * Q_ORDER, int(math.ceil(3.0 / (config.q_cutoff_hz * dt)))))
    return np.clip(filtfilt(b, a, raw, padtype="odd", padlen=pad), band[0], band[1])


def run_episode(env: gym.Env, controller: Any, seed: int, d: np.ndarray | None,
                margin: float) -> tuple[dict[str, Any], np.ndarray]:
    """One episode of the base controller tracking yd + d (d None: the base controller alone).

    Returns the episode's metrics (agents.evaluation.episode_metrics) and the true error on the grid
    t = k dt, k = 0..n (NaN-free: periods not reached hold 0).
    """
    base = env.unwrapped
    dt = base.core.dt
    n = base.core.n_steps
    u_max = base.core.u_max
    sim = base.sim
    _, info = env.reset(seed=seed)
    controller.reset()
    e_grid = np.zeros(n + 1)
    e_grid[0] = info["error"]
    if d is not None:
        dd, ddd = correction_rates(d, dt)
    ts, es, us = [], [], []
    terminated = False
    for k in range(n):
        meas = sim.meas.copy()
        if d is not None:
            m = margin * (meas[M_F1] + meas[M_F2])
            dk = min(max(d[k], -meas[M_F1] + m - meas[M_YD]), meas[M_F2] - m - meas[M_YD])
            meas[M_YD] += dk
            meas[M_DYD] += dd[k]
            meas[M_DDYD] += ddd[k]
        u = controller(meas)
        _, _, terminated, truncated, info = env.step(np.array([u / u_max], dtype=np.float64))
        ts.append(info["t"])
        es.append(info["error"])
        us.append(info["u"])
        e_grid[k + 1] = info["error"]
        if terminated or truncated:
            break
    metrics = episode_metrics(np.array(ts), np.array(es), np.array(us), base.scenario, terminated)
    return metrics, e_grid


def run_ilc(scenario: str | Scenario, base: str = "C1", iterations: int = 10,
            seeds: list[int] | None = None, config: ILCConfig = ILCConfig()) -> list[dict[str, Any]]:
    """``iterations + 1`` episodes of the same scenario; returns their metrics, each with
    ``"iteration"``: index 0 is the base controller alone, index k the episode run with the
    correction learned from episodes 0..k-1. ``seeds[k]`` is episode k's noise seed (default
    20_000 + k). Deterministic for given seeds. Only for a repeated trajectory (module docstring).
    """
    check_choice("base", base, BASES)
    if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 0:
        raise ValueError(f"iterations = {iterations!r} is refused; accepted: an int >= 0")
    if not isinstance(config, ILCConfig):
        raise TypeError(f"config = {config!r} is refused; accepted: an ILCConfig")
    seeds = [DEFAULT_SEED0 + k for k in range(iterations + 1)] if seeds is None else list(seeds)
    if len(seeds) != iterations + 1:
        raise ValueError(f"seeds has {len(seeds)} entries; iterations + 1 = {iterations + 1} are wanted")
    sc = make_scenario(scenario)
    dt = sc.control_period
    q_filter(config.q_cutoff_hz, dt)  # refuse a cutoff above Nyquist before any episode
    band = correction_band(sc, config.bound_margin)
    env = gym.make("HydroServo-v0", scenario=sc)
    controller = make_controller(base, sc)
    out: list[dict[str, Any]] = []
    d: np.ndarray | None = None
    try:
        for k, seed in enumerate(seeds):
            metrics, e_grid = run_episode(env, controller, seed, d, config.bound_margin)
            out.append({**metrics, "iteration": k, "seed": seed})
            if k < iterations:
                d = ilc_update(np.zeros(sc.n_steps) if d is None else d, e_grid, dt, config, band)
    finally:
        env.close()
    return out


__all__ = ["BASES", "ILCConfig", "correction_band", "correction_rates", "ilc_update", "q_filter",
           "run_episode", "run_ilc"]
