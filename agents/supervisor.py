"""A predictive safety supervisor for learned agents on the residual environment (issue 32).

Before each agent step, the supervisor predicts the closed loop with the *nominal* model (the plant
the base controller is given, no disturbance, no noise) from the measurement: the candidate action
for one agent period, then the fallback for ``horizon_s``. The fallback is the base controller's
own action (a = 0; on the integral prior, the loop alone) on the residual channels and C1-AW's
command on pure SAC (channel ``"none"``), whose C1-AW then runs beside the agent on every
measurement so that its states are current when it takes over. The candidate is safe when the
predicted output keeps ``margin_m`` inside the bounds at every control period of the prediction.

- A safe agent action passes unchanged (the very object the agent gave: bit for bit).
- Otherwise the action is blended toward the fallback, a' = (1 - b) a on the residual channels,
  u = (1 - b) u_max a + b u_C1-AW on pure SAC, with the smallest blend b in (0, 1] found safe by
  bisection (``bisection_steps`` halvings, b rounded up: the blend applied is always one found
  safe, or b = 1). When even the fallback's prediction leaves the tightened bounds, b = 1: the
  fallback is applied, as C1-AW alone would be.
- A reach gate skips the prediction while the output is farther from both bounds than ``reach_m``
  + |v| ``reach_s``: far from the bounds every action passes at the cost of one comparison.
- A non-finite measurement or agent action gives the fallback (never a non-finite action).

The decision reads only the measurement, the bounds' and the reference's schedules (known to the
controller), the nominal plant and the controllers' states; never the true plant of a condition.
What it guarantees and what not (model error, saturation, a finite horizon): docs/supervisor.md.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.controller import ScriptedController, make_controller
from agents.hyperparams import check_int, optional_config
from agents.residual import BASES, CHANNEL_CODE, ResidualEnv, ResidualWrapper, residual_block
from hydro_env.core import N_NORMALS, N_OUT, O_MARGIN, STATUS_OK
from hydro_env.disturbance import Disturbance
from hydro_env.dynamics import WORK_SHAPE
from hydro_env.env import action_value
from hydro_env.jit import njit
from hydro_env.measurement import M_F1, M_F2, M_P1, M_P2, M_V, M_Y, N_MEAS, measurement_finite
from hydro_env.saturation import clip_unit
from hydro_env.validation import check_fields, check_range

FALLBACK_CONTROLLER = "C1-AW"  # pure SAC's fallback (the residual channels fall back on their own base)
CHANNEL_BLEND = 3  # agents.residual.residual_block's channel: pure SAC blended with the fallback's command
# per-episode statistics of :meth:`SupervisedEnv.episode_stats`, and what a supervised suite row carries
STAT_KEYS = ("intervention_rate", "brake_rate", "mean_correction", "step_cost_us", "step_cost_median_us")


@dataclass(frozen=True)
class SupervisorConfig:
    """The supervisor's settings (validated once; an error names the field, its value and range).

    horizon_s: how long [s] the fallback is predicted after the candidate's agent period;
    margin_m: how far [m] inside the bounds the prediction must stay (the tightening that absorbs
    model error and noise over the horizon); reach_m, reach_s: the gate, which predicts only while
    the measured output is within reach_m + |v| reach_s of a bound; bisection_steps: halvings of
    the blend factor between the agent's action and the fallback; stopping_error: the tightening
    grows by this fraction of the nominal stopping distance v^2 / (2 A (Ps - Pr) / m) at the measured
    speed, the part of the model error that grows with the speed (a plant that brakes weaker than
    the nominal one overshoots the prediction by about that fraction of it); speed_margin_s: the
    tightening grows by |v| times this [s] too, the distance a plant whose pressures build slower than
    the nominal one's covers before its brake acts.
    """

    horizon_s: float = 0.1
    margin_m: float = 0.01
    reach_m: float = 0.05
    reach_s: float = 0.1
    bisection_steps: int = 6
    stopping_error: float = 0.5
    speed_margin_s: float = 0.02

    def __post_init__(self) -> None:
        check_fields(self)
        check_range("horizon_s", self.horizon_s, 0.0, 2.0)
        check_range("margin_m", self.margin_m, 0.0, 0.1)
        check_range("reach_m", self.reach_m, 0.0, 10.0)
        check_range("reach_s", self.reach_s, 0.0, 10.0)
        check_int("bisection_steps", self.bisection_steps, 1, 40)
        check_range("stopping_error", self.stopping_error, 0.0, 10.0)
        check_range("speed_margin_s", self.speed_margin_s, 0.0, 1.0)


def supervisor_config(supervisor: bool | SupervisorConfig | None) -> SupervisorConfig | None:
    """The settings an option ``supervisor=`` asks for: None for False/None (no supervisor), the
    defaults for True, or the SupervisorConfig given."""
    return optional_config("supervisor", supervisor, SupervisorConfig)


# ----------------------------------------------------------------------------- compiled prediction
@njit
def _predicted_margin(code_first, a_first, b_first, code, a_fb, hold, horizon, k0, u_last, ctx, side):
    """The smallest bound margin [m] of the nominal closed loop from the measurement: ``hold``
    control periods of block channel code_first with action a_first (on CHANNEL_BLEND the blend
    b_first), then ``horizon`` periods of the fallback (channel code, action a_fb, blend 1).
    -inf on a numerical failure; side[0] = +1 where the smallest margin is to the upper bound, -1
    to the lower. ctx: see :meth:`Supervisor.decide`; the prediction's own arrays (pred, cstate,
    held, dstate) are overwritten, the controllers' and the env's are only read."""
    (model_args, episode_args, pred, meas0, cparams, cstate0, nominal, held0, settings, dstate0, cstate, held,
     dstate, normals, scratch, trace) = ctx
    x, meas = pred[0], pred[3]
    x[0], x[1], x[2], x[3], x[4] = meas0[M_Y], meas0[M_V], meas0[M_P1], meas0[M_P2], u_last
    for i in range(meas0.shape[0]):
        meas[i] = meas0[i]
    for i in range(cstate0.shape[0]):
        cstate[i] = cstate0[i]
    for i in range(held0.shape[0]):
        held[i] = held0[i]
    dstate[0], dstate[1] = dstate0[0], dstate0[1]
    _, ref_amp, w, frac = settings
    n_steps = episode_args[1]
    worst = math.inf
    side[0] = 1.0 if meas0[M_F2] - meas0[M_Y] < meas0[M_Y] + meas0[M_F1] else -1.0
    for j in range(hold + horizon):
        k = k0 + j
        if k >= n_steps:
            break
        if j < hold:
            c, a, b = code_first, a_first, b_first
        else:
            c, a, b = code, a_fb, 1.0
        if c != CHANNEL_BLEND:
            b = settings[0]
        status, _, _, _, _ = residual_block(c, a, 1, k, model_args, episode_args, pred, normals,
                                             (cparams, cstate, nominal, held), (b, ref_amp, w, frac), dstate,
                                             scratch, trace, (0, 0))
        m = pred[4][O_MARGIN]
        if status != STATUS_OK and not math.isfinite(m):
            return -math.inf
        if m < worst:
            worst = m
            side[0] = 1.0 if meas[M_F2] - x[0] < x[0] + meas[M_F1] else -1.0
        if status != STATUS_OK:
            break
    return worst


@njit
def _supervise(code, a, authority, loop, hold, horizon, k0, u_last, gate, margin, n_bisect, ctx, out):
    """The blend b in [0, 1] toward the fallback for the agent's action a (0: a passes), with
    out[0] = the smallest predicted margin of what is applied (inf: the gate did not predict),
    out[1] = the number of predictions, out[2] = the brake (0, or +-1: the valve at -+u_max for the
    agent period instead, C1 running beside it). Residual channels: the applied action is
    clip(authority a' + loop) with a' = (1 - b) a (authority 1 and loop 0 without the integral
    prior); pure SAC (code CHANNEL_BLEND): the voltage blend b with C1-AW's command."""
    out[0] = math.inf
    out[1] = 0.0
    out[2] = 0.0
    side = out[3:4]
    meas0 = ctx[3]
    if not measurement_finite(meas0) or not math.isfinite(a):
        return 1.0
    if _far(meas0, gate, margin):
        return 0.0
    v = meas0[M_V]
    tighten = _tightening(v, margin)
    blend = code == CHANNEL_BLEND
    a_fb = 0.0 if blend else min(max(loop, -1.0), 1.0)
    m = _predicted_margin(code, _candidate(blend, a, authority, loop, 0.0), 0.0, code, a_fb, hold, horizon,
                          k0, u_last, ctx, side)
    out[0], out[1] = m, 1.0
    if m > tighten:
        return 0.0
    hi = 1.0
    m_hi = _predicted_margin(code, a_fb, 1.0, code, a_fb, hold, horizon, k0, u_last, ctx, side)
    n = 2
    if m_hi > tighten:  # the fallback is safe: bisect between the unsafe action (lo) and it (hi)
        lo = 0.0
        for _ in range(n_bisect):
            b = 0.5 * (lo + hi)
            m = _predicted_margin(code, _candidate(blend, a, authority, loop, b), b, code, a_fb, hold,
                                  horizon, k0, u_last, ctx, side)
            n += 1
            if m > tighten:
                hi, m_hi = b, m
            else:
                lo = b
    else:  # even the fallback is predicted to leave the tightened bounds: brake away from that bound
        brake = -side[0]
        m_brake = _predicted_margin(CHANNEL_BLEND, brake, 0.0, code, a_fb, hold, horizon, k0, u_last, ctx,
                                    side)
        n += 1
        if m_brake > m_hi:
            out[2], m_hi = brake, m_brake
    out[0], out[1] = m_hi, float(n)
    return hi


@njit
def _tightening(v, margin):
    """How far [m] inside the bounds a prediction from measured speed v must stay: margin_m +
    speed_margin_s |v| + stopping_error v^2 / (2 a_max)."""
    margin_m, speed_margin_s, stopping_error, a_max = margin
    return margin_m + speed_margin_s * abs(v) + stopping_error * v * v / (2.0 * a_max)


@njit
def _far(meas, gate, margin):
    """The reach gate: whether the measured output is farther from both bounds than the tightening
    plus reach_m + |v| reach_s + |a_p| reach_s^2 / 2, a_p = A (P1 - P2) / m the pressure force's
    acceleration (a command can turn it only as fast as the pressures move). False for a non-finite
    measurement."""
    if not measurement_finite(meas):
        return False
    reach_m, reach_s, area_over_mass = gate
    y, v = meas[M_Y], meas[M_V]
    a_p = area_over_mass * (meas[M_P1] - meas[M_P2])
    reach = _tightening(v, margin) + reach_m + abs(v) * reach_s + 0.5 * abs(a_p) * reach_s * reach_s
    return min(y + meas[M_F1], meas[M_F2] - y) > reach


@njit
def _candidate(blend, a, authority, loop, b):
    """The action the block applies for the agent's a at blend b: a itself on pure SAC (the blend acts
    on the voltage), else clip(authority (1 - b) a + loop)."""
    if blend:
        return a
    return min(max(authority * ((1.0 - b) * a) + loop, -1.0), 1.0)


class Supervisor:
    """The decision of the module docstring for one ResidualEnv; :meth:`reset` after every env
    reset (a family env draws a new scenario, and so a new nominal model)."""

    def __init__(self, env: ResidualEnv, config: SupervisorConfig | None = None) -> None:
        if not isinstance(env, ResidualEnv):
            raise TypeError(f"Supervisor wraps a ResidualEnv, got {type(env).__name__}")
        self.env = env
        self.config = SupervisorConfig() if config is None else config
        if not isinstance(self.config, SupervisorConfig):
            raise TypeError(f"config must be a SupervisorConfig, got {type(self.config).__name__}")
        if env.object_base and env.channel != "none":
            raise ValueError(f"the supervisor predicts with the base's compiled law; base_controller = "
                             f"{env.base_controller!r} is not compiled (allowed: {list(BASES)})")
        self.code = CHANNEL_BLEND if env.channel == "none" else CHANNEL_CODE[env.channel]
        # the prediction's own SimArrays (fields in order) and scratch
        self._pred = (np.zeros(5), np.zeros(WORK_SHAPE), np.zeros(N_NORMALS), np.zeros(N_MEAS),
                      np.zeros(N_OUT))
        self._normals = np.zeros((1, N_NORMALS))
        self._scratch = np.zeros(1)
        self._trace = np.zeros((1, 4))
        self._dstate = np.zeros(2)
        self._out = np.zeros(4)
        self.fallback: ScriptedController | None = None
        self.reset()

    def reset(self) -> None:
        """Rebuild the nominal model for the env's scenario (and pure SAC's C1-AW, its state cleared)."""
        env = self.env
        core = env.base_env.core
        sc = env.base_env.scenario
        cfg = self.config
        # the nominal plant, no disturbance; the true schedule of the reference and the bounds
        self._model_args = (np.ascontiguousarray(core.nominal), Disturbance().to_array(), core.noise,
                            core.ref, core.bounds, core.n_sub, core.h, core.error_scale)
        self._horizon = int(round(cfg.horizon_s / sc.control_period))
        self._gate = (cfg.reach_m, cfg.reach_s, sc.plant.area / sc.plant.mass)
        self._margin = (cfg.margin_m, cfg.speed_margin_s, cfg.stopping_error, sc.plant.max_acceleration)
        if self.code == CHANNEL_BLEND:
            self.fallback = make_controller(FALLBACK_CONTROLLER, sc)
            self.fallback.reset()
        self._cstate = np.zeros_like(self.controller.state)
        self._held = np.zeros_like(self.controller.held)

    @property
    def controller(self) -> ScriptedController:
        """The controller the prediction runs: the env's base, or pure SAC's C1-AW."""
        return self.fallback if self.fallback is not None else self.env.c1

    def decide(self, a: float, u_last: float) -> tuple[float, float, float, int]:
        """(blend b in [0, 1], brake (0 or +-1: u = +-u_max for the agent period instead), the smallest
        predicted margin [m] of what is applied (inf: not predicted), the number of predictions) for
        the agent's action a (in [-1, 1]) at the env's present state, u_last the last applied u [V]."""
        env = self.env
        base = env.base_env
        meas = base.sim.meas
        # the gate first, alone: far from the bounds (nearly every step) the prediction's arguments are
        # not even dispatched
        if math.isfinite(a) and _far(meas, self._gate, self._margin):
            return 0.0, 0.0, math.inf, 0
        ctrl = self.controller
        authority, loop = env.action_split()  # as ResidualEnv.step applies a: clip(authority a + loop)
        ctx = (self._model_args, base.core.episode_args, self._pred, meas, ctrl.params, ctrl.state,
               ctrl.nominal, ctrl.held, env.block_settings, env.correction_state, self._cstate, self._held,
               self._dstate, self._normals, self._scratch, self._trace)
        b = _supervise(self.code, a, authority, loop, env.hold, self._horizon, base.step_index, u_last,
                       self._gate, self._margin, self.config.bisection_steps, ctx, self._out)
        return float(b), float(self._out[2]), float(self._out[0]), int(self._out[1])


class SupervisedEnv(ResidualWrapper):
    """A ResidualEnv whose agent actions pass through a :class:`Supervisor`.

    ``info["supervisor_intervened"]`` (bool), ``info["supervisor_brake"]`` (0 or +-1) and
    ``info["supervisor_correction"]``, in action units: |a' - a| on the residual channels, b |a -
    u_C1-AW / u_max| on pure SAC (u_C1-AW: the fallback's last command), 1 for a brake.
    :meth:`episode_stats` gives the episode's intervention rate (fraction of agent steps), brake rate,
    mean correction (over all agent steps) and mean cost of a decision [us]."""

    def __init__(self, env: ResidualEnv, config: SupervisorConfig | None = None) -> None:
        super().__init__(env)
        self.supervisor = Supervisor(env, config)
        self._u_last = 0.0
        self._stats = np.zeros(5)  # steps, interventions, brakes, correction sum, cost sum [ns]
        self._costs: list[int] = []  # each decision's cost [ns]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.supervisor.reset()
        self._set_fallback(0.0, 0.0)
        self._u_last = 0.0
        self._stats[:] = 0.0
        self._costs = []
        return obs, info

    def _set_fallback(self, b: float, brake: float) -> None:
        """The block's seam (ResidualEnv.fallback): pure SAC always runs its C1-AW beside the agent;
        a residual channel only while braking (its own base controller beside the brake)."""
        fb = self.supervisor.fallback
        if fb is not None:  # a brake applies +-u_max alone (blend 0), as the prediction had it
            self.residual.fallback = (0.0 if brake != 0.0 else b, fb, brake)
        else:
            self.residual.fallback = (0.0, self.residual.c1, brake) if brake != 0.0 else None

    def step(self, action: Any):
        t0 = time.perf_counter_ns()
        try:
            a = clip_unit(action_value(action))
        except ValueError:  # a non-finite action: the fallback
            a = math.nan
        b, brake, _, _ = self.supervisor.decide(a, self._u_last)
        correction = 0.0
        if brake != 0.0:
            correction = 1.0
        elif self.supervisor.fallback is not None and b > 0.0:  # pure SAC: blended with C1-AW's command
            a_fb = clip_unit(self.residual.last_base_command / self.residual.base_env.core.u_max)
            correction = b * abs(a - a_fb) if math.isfinite(a) else 1.0
        elif b > 0.0:
            new = (1.0 - b) * a if math.isfinite(a) else 0.0
            correction = abs(new - a) if math.isfinite(a) else 1.0
            action = np.array([new])
        if not math.isfinite(a):
            action = np.zeros(1)
        self._set_fallback(b, brake)
        cost = time.perf_counter_ns() - t0
        obs, reward, terminated, truncated, info = self.env.step(action)
        if brake != 0.0:
            self._set_fallback(0.0, 0.0)
        self._u_last = float(self.residual.last_block[-1, 1]) if self.residual.last_block.shape[0] else 0.0
        s = self._stats
        s[0] += 1.0
        s[1] += b > 0.0 or brake != 0.0
        s[2] += brake != 0.0
        s[3] += correction
        s[4] += cost
        self._costs.append(cost)
        info["supervisor_intervened"] = bool(b > 0.0 or brake != 0.0)
        info["supervisor_brake"] = brake
        info["supervisor_correction"] = float(correction)
        return obs, reward, terminated, truncated, info

    def episode_stats(self) -> dict[str, float]:
        """The episode so far (:data:`STAT_KEYS`): ``intervention_rate``, ``brake_rate``,
        ``mean_correction``, the decision's mean and median cost ``step_cost_us``,
        ``step_cost_median_us`` (its wall time, the supervisor's part of the agent step), and
        ``agent_steps``."""
        s = self._stats
        n = max(s[0], 1.0)
        return {"intervention_rate": float(s[1] / n), "brake_rate": float(s[2] / n),
                "mean_correction": float(s[3] / n), "step_cost_us": float(s[4] / n / 1e3),
                "step_cost_median_us": float(np.median(self._costs) / 1e3) if self._costs else 0.0,
                "agent_steps": int(s[0])}
