"""Residual learning on top of C1, as a Gymnasium wrapper of HydroServo-v0.

C1 runs every control period (1 ms) on the raw measurement; the agent decides every
``agent_period`` (10 ms by default) and its action a in [-1, 1] is held in between. Channels:

- ``"voltage"``: u = sat(u_C1 + s a), s = ``authority_V``. ``authority_V="auto"`` measures the
  mean |u| that C1 itself uses in the scenario's steady window (one noise-seeded rollout) and takes
  ``authority_factor`` times it: in Example 3 that is tenths of a volt, not volts.
- ``"reference"``: C1 tracks yd + d, d = a smooth, bounded correction: the held target D a passes
  through a critically damped second-order filter (``ref_filter_hz``), so d, dd/dt and d2d/dt2 are
  continuous and C1 gets their exact values. yd + d stays at least ``ref_bound_margin`` (F1 + F2)
  inside the bounds at every control period: the target is clipped to that band,
  and since the filter lags behind moving bounds, its state is projected onto the band too before
  C1 reads it (d on the band's edge, dd/dt no faster outward than the edge moves, so the shaped
  reference rides the edge with the edge's rate; inactive, bit for bit, whenever the filter state
  is inside). On the edge the second derivative stays the filter's (the bounds' curvature is not
  measured; C1 does not read d2yd/dt2). C1's constraint guarantee then carries over: it holds for
  any reference strictly inside the bounds with bounded first derivative, as long as C1 itself is
  feasible (the pressure-limited acceleration suffices).
- ``"none"``: no base controller, u = u_max a (pure SAC on the same environment and decision rate).

The base (``base_controller``, one of :data:`RESIDUAL_BASES`): C1 or C1-AW, compiled laws whose agent
period runs in one compiled call (:func:`residual_block`), or the nominal MPC (agents.mpc), a Python
object that :func:`python_block` calls once per period with the same reference shaping and plant
kernel; where the residual changed its command, the MPC's estimator is told the command applied. What
runs the base's compiled law elsewhere refuses the MPC: the reward baseline ``"base"``'s shadow plant
and the safety supervisor's prediction.

a = 0 gives the base exactly, bit for bit (voltage: u_C1 + 0; reference: d stays 0). On an env that
draws its scenario from a family, the base controller is rebuilt at every reset for the draw's nominal
plant. The observation is the environment's (see hydro_env.observation; its layout, "full" or
"deployable", is the wrapped env's) plus four features: symlog(u_C1 / s) (the base action),
the previous agent action, d / D and the correction rate dd / (D w_f) (:data:`EXTRA_FIELDS`). With
``error_mean_s`` = tau > 0 a fifth, ``"error_mean"``: the leaky mean over tau of the observed
log-error (the env's ``log_error`` feature, symlog(e_meas / error_scale)), updated every agent
period, m_{k+1} = m_k + (T / tau) (f_{k+1} - m_k) from m_0 = 0. It is the error's recent history, which
a deployed controller has too: with it a memoryless policy can act like an integral loop around
the base controller and learn the plant's systematic error (a scripted a = -K m already cuts
C1-AW's median Az on envelope-v0 by about half: docs/generalization.md). With
``integral_prior_gain`` = k > 0 as well, that loop (agents.integral_action) is the agent's prior: the
action applied is clip(s a + clip(-k m)), so a = 0 gives the loop bit for bit and the agent learns a
residual on it (its own a is what ``prev_agent_action`` holds). ``residual_authority`` = s in (0, 1]
(default 1) bounds that residual to s of the action range on top of the loop: the learned part
can then move the loop's correction by at most s D.

With ``error_activity_s`` = tau_f > 0 one more feature, ``"error_activity"``: h, the leaky mean
over ``error_activity_window_s`` = tau_w of min(|g|, 1), g the leaky mean over tau_f of the
observed log-error (both updated every agent period, as m is). Measurement noise averages out of g;
the error's slow part (friction, disturbances, mismatch) does not. So h tells a draw whose base (or
loop) tracks to the noise floor from one where it does not, from the measurement history alone: a
deployable statistic of the kind a rapid-motor-adaptation encoder learns. The cap lets a start
transient's error (many error scales) leave h within a few tau_w instead of dominating it for
seconds. With ``residual_gate`` = (h_lo, h_hi) as well, the agent's own action is scaled by the
gate w = clip((h - h_lo) / (h_hi - h_lo), 0, 1) on the h it observed: the action applied is
clip(w s a + loop) (w a without the prior). Where the loop is already at the noise floor the
residual then vanishes and cannot cost; any a gives the loop there, bit for bit.

Reward: the mean of the environment's rewards over the agent period (the termination penalty
included). Five training options change it, never the observation or the action (so a run is
evaluated the same either way):

- ``action_penalty`` = lambda >= 0: minus lambda |a| per agent step, a the agent's own action in
  [-1, 1] (on the integral prior, the residual on it, not the loop's part). It pulls the policy
  toward a = 0, the base controller (or the loop) alone, where the agent cannot tell that acting
  pays.
- ``action_rate_penalty`` = mu >= 0: minus mu |a_k - a_(k-1)| per agent step (a_(-1) = 0), the
  change of the agent's own action: it prices the high-frequency chatter of the residual, which
  off the training plants can close a limit cycle with the valve's lag (docs/beyond-the-loop.md).

- ``reward_error_scales`` = c in [1e-3, 1]: the reward's error scale in the scenario's error
  scales, r = -log(1 + |e| / (c error_scale)) per period (the environment's reward at c = 1, bit for
  bit). Below the errors that matter, the reward is a log-error, so a 10 % gain counts the same on
  a draw tracked to micrometres as on one tracked to tens of micrometres, as the suites' median
  ratios and the checkpoint selection's geometric mean weigh it; at c = 1 (0.1 mm in the families)
  it is nearly linear in |e| there, so an agent may trade a large relative loss on an easy draw for
  the same absolute gain on a hard one.

- ``reward_window="steady"``: only periods that end inside the scenario's steady window count (the
  window the suites' Az is taken over); the start transient then earns nothing, the penalty still
  applies.
- ``reward_baseline="base"``: minus the reward the base controller alone earns on a shadow plant
  that starts from the same state, sees the same draw and the same measurement noise (the same
  normals, period by period). The result is the per-period improvement over the base: 0 at a = 0,
  bit for bit. The shadow's reward does not depend on the agent's actions, so the optimal policy is
  unchanged, but how hard a draw is (its base error) no longer enters the critic's targets. It is a
  simulation device for training; a deployed controller does not need it. After the shadow
  leaves the bounds it stops, and the baseline is 0 from then on.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.controller import BASES as BASES  # re-exported: the compiled base controllers
from agents.controller import KIND_C1, KIND_OBJECT, ScriptedController, controller_step, make_controller
from agents.controller import RESIDUAL_BASES as RESIDUAL_BASES  # re-exported: every residual agent's base
from agents.integral_action import ERROR_MEAN_FIELD as ERROR_MEAN_FIELD  # re-exported
from agents.integral_action import integral_action
from agents.mpc import MPCController
from hydro_env.core import O_ERROR, O_REWARD, EpisodeSpec, KernelModel, SimArrays, control_step, step_sim
from hydro_env.env import HydroServoEnv, action_value
from hydro_env.jit import njit
from hydro_env.measurement import M_DDYD, M_DF1, M_DF2, M_DYD, M_F1, M_F2, M_YD
from hydro_env.observation import OBS_LIMIT, symlog
from hydro_env.saturation import clip_unit, saturate
from hydro_env.scenario import Scenario
from hydro_env.termination import STATUS_OK
from hydro_env.validation import check_choice, check_positive, check_range

CHANNELS = ("voltage", "reference", "none")
N_EXTRA = 4
# the names of the features ResidualEnv appends to the env's observation, and the optional fifth
EXTRA_FIELDS = ("base_action", "prev_agent_action", "ref_correction", "ref_correction_rate")
# the error-activity feature's name (error_activity_s > 0), after "error_mean" when both are there
ERROR_ACTIVITY_FIELD = "error_activity"
# the error-activity feature's cap on |g| (in log-error units, about one error scale)
ACTIVITY_CAP = 1.0
REWARD_WINDOWS = ("episode", "steady")
REWARD_BASELINES = ("none", "base")
# the largest action_penalty: above it |a| costs more than the tracking reward can give (about 1 per step)
ACTION_PENALTY_MAX = 10.0
REWARD_ERROR_SCALES_RANGE = (1e-3, 1.0)


def c1_command_scale(scenario: Scenario, seed: int = 12345, base: str = "C1") -> float:
    """Mean |u| [V] that the base controller applies over the scenario's steady window (one rollout,
    noise seeded)."""
    from agents.rollout import L_T, L_U, rollout

    tr = rollout(make_controller(base, scenario), scenario, seed=seed)
    t = tr[L_T]
    sel = (t >= scenario.steady_window[0]) & (t <= scenario.steady_window[1])
    u = np.abs(tr[L_U][sel]) if np.any(sel) else np.abs(tr[L_U])
    return float(max(u.mean(), 1e-3))


def check_residual_authority(value: float, integral_prior_gain: float) -> float:
    """``residual_authority`` as a float in (0, 1]; a value other than 1 needs the integral prior
    (without one it would only rescale the channel, which ref_amplitude / authority_factor do)."""
    s = check_range("residual_authority", value, 0.0, 1.0, low_open=True)
    if s != 1.0 and integral_prior_gain == 0.0:
        raise ValueError(f"residual_authority = {value!r} bounds the residual on the integral prior: give "
                         "integral_prior_gain > 0 as well (without one, scale the channel by "
                         "ref_amplitude or authority_factor)")
    return s


class ResidualEnv(gym.Wrapper):
    """C1 + a learned residual on HydroServo-v0 (see the module docstring for the channels)."""

    def __init__(self, env: gym.Env, channel: str = "voltage", agent_period: float = 0.01,
                 authority_V: float | str = "auto", authority_factor: float = 1.0,
                 ref_amplitude: float | None = None, ref_filter_hz: float = 2.0,
                 ref_bound_margin: float = 0.05, base_controller: str = "C1",
                 error_mean_s: float = 0.0, integral_prior_gain: float = 0.0,
                 reward_window: str = "episode", reward_baseline: str = "none",
                 residual_authority: float = 1.0, action_penalty: float = 0.0,
                 action_rate_penalty: float = 0.0,
                 reward_error_scales: float = 1.0, error_activity_s: float = 0.0,
                 error_activity_window_s: float = 1.0,
                 residual_gate: tuple[float, float] | None = None) -> None:
        super().__init__(env)
        base = env.unwrapped
        if not isinstance(base, HydroServoEnv):
            raise TypeError(f"ResidualEnv wraps HydroServo-v0, got {type(base).__name__}")
        self.base_env: HydroServoEnv = base
        self._sim_args = tuple(base.sim)  # the env's live arrays, as the block kernel takes them
        sc = base.scenario
        self.channel = check_choice("channel", channel, CHANNELS)
        dt = sc.control_period
        ratio = check_positive("agent_period", agent_period) / dt
        if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(f"agent_period = {agent_period!r} must be a positive multiple of the "
                             f"control period {dt} s")
        self.hold = int(round(ratio))
        self.agent_period = self.hold * dt
        self.base_controller = check_choice("base_controller", base_controller, RESIDUAL_BASES)
        self.c1: ScriptedController | MPCController = make_controller(self.base_controller, sc)
        # a base that is a Python object (the MPC) runs in python_block, the compiled laws in
        # residual_block; the same periods either way
        self.object_base = self.c1.kind == KIND_OBJECT
        if authority_V == "auto":
            factor = check_range("authority_factor", authority_factor, 1e-3, 1e3)
            scale = c1_command_scale(sc, base=self.base_controller) if channel == "voltage" else 0.0
            self.authority_V = factor * scale
        else:
            self.authority_V = check_range("authority_V", authority_V, 0.0, sc.u_max, low_open=True)
        self.u_scale = self.authority_V if channel == "voltage" else sc.u_max
        # the reference correction's size: by default three error scales (0.3 mm in example3)
        self.ref_amplitude = check_positive(
            "ref_amplitude", 3.0 * sc.error_scale if ref_amplitude is None else ref_amplitude)
        self.ref_omega = 2.0 * math.pi * check_range("ref_filter_hz", ref_filter_hz, 0.1, 100.0)
        self.ref_bound_margin = check_range("ref_bound_margin", ref_bound_margin, 0.0, 0.45)
        # the error-history feature: its time constant [s] (0 = none) and the env's log_error slot (every
        # layout has one)
        self.error_mean_s = check_range("error_mean_s", error_mean_s, 0.0, 100.0)
        if self.error_mean_s > 0.0 and self.error_mean_s < self.agent_period:
            raise ValueError(f"error_mean_s = {error_mean_s!r} s is outside the allowed range: 0 (none) "
                             f"or at least the agent period {self.agent_period} s")
        self._log_error_slot = (base.observation_fields.index("log_error")
                                if self.error_mean_s > 0.0 else -1)
        self._error_mean = 0.0
        self.integral_prior_gain = check_range("integral_prior_gain", integral_prior_gain, 0.0, 1e4)
        if self.integral_prior_gain > 0.0 and self.error_mean_s == 0.0:
            raise ValueError(f"integral_prior_gain = {integral_prior_gain!r} acts on the error-history "
                             "feature: give error_mean_s > 0 as well")
        self.residual_authority = check_residual_authority(residual_authority, self.integral_prior_gain)
        self.error_activity_s, self.error_activity_window_s = check_error_activity(
            error_activity_s, error_activity_window_s, self.agent_period)
        if self.error_activity_s > 0.0 and "log_error" not in base.observation_fields:
            raise ValueError("error_activity_s needs the env's log_error feature")
        self._activity_slot = base.observation_fields.index("log_error") if self.error_activity_s > 0 else -1
        self._activity = np.zeros(2)  # (g, h): the fast mean of the log-error, the mean of min(|g|, cap)
        self.residual_gate = check_residual_gate(residual_gate, self.error_activity_s)
        self.reward_window = check_choice("reward_window", reward_window, REWARD_WINDOWS)
        self.reward_baseline = check_choice("reward_baseline", reward_baseline, REWARD_BASELINES)
        self.action_penalty = check_range("action_penalty", action_penalty, 0.0, ACTION_PENALTY_MAX)
        self.action_rate_penalty = check_range("action_rate_penalty", action_rate_penalty, 0.0,
                                               ACTION_PENALTY_MAX)
        self.reward_error_scales = check_range("reward_error_scales", reward_error_scales,
                                               *REWARD_ERROR_SCALES_RANGE)
        if self.reward_error_scales != 1.0 and self.reward_baseline == "base":
            raise ValueError(f"reward_error_scales = {reward_error_scales!r} rescales the agent's reward but "
                             "not the base's on the shadow plant: with reward_baseline = 'base' it must "
                             "be 1.0")
        if self.reward_baseline == "base" and self.object_base:
            raise ValueError(f"reward_baseline = 'base' runs the base on a compiled shadow plant; "
                             f"base_controller = {base_controller!r} is not compiled (accepted there: "
                             "'none')")
        if self.reward_baseline == "base" and self.channel == "none":
            raise ValueError("reward_baseline = 'base' needs a base controller; channel = 'none' has "
                             "none (accepted there: 'none')")
        self._shadow: _Shadow | None = None
        # the block kernel's settings, fixed for the env's life, and the reward's step window, fixed
        # per scenario (set again at each reset: a family draws a new one)
        self._block_settings = (self.authority_V, self.ref_amplitude, self.ref_omega, self.ref_bound_margin)
        self._reward_k = self._reward_steps()
        n = len(self.observation_fields)
        self.observation_space = spaces.Box(-OBS_LIMIT, OBS_LIMIT, shape=(n,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._d = np.zeros(2)  # reference correction d [m] and its rate [m/s]
        self._scratch = np.zeros(1)
        self._trace = np.zeros((self.hold, 4))
        self._obs = np.zeros(n, dtype=np.float32)
        self.last_block = self._trace[:0]
        self._prev_a = 0.0
        self._u_base = 0.0
        # agents.supervisor's seam: (blend b, a controller, brake) makes the block apply (1 - b) u_max a
        # + b u_controller on pure SAC, the controller run on every measurement; a brake of +-1 applies
        # +-u_max for the step instead, on any channel, the controller beside it (None: as above)
        self.fallback: tuple[float, ScriptedController, float] | None = None

    # read-only views of the state, the seam the safety supervisor (agents.supervisor) predicts from
    @property
    def error_mean(self) -> float:
        """The error-history feature m (the leaky mean of the log-error) as the agent saw it last."""
        return self._error_mean

    @property
    def error_activity(self) -> float:
        """The error-activity feature h as the agent saw it last (0 without the feature)."""
        return float(self._activity[1])

    def action_split(self) -> tuple[float, float]:
        """(scale, loop) of the action the next step applies for the agent's action a: clip(scale a +
        loop), scale = the residual's authority times the gate's w (1 and 0 without the prior or
        the gate), both from the observation the agent saw last."""
        scale, loop = 1.0, 0.0
        if self.integral_prior_gain > 0.0:  # the loop on the feature the agent saw, as a float32
            scale = self.residual_authority  # action of the action space (the loop's policy)
            loop = float(np.float32(integral_action(self.integral_prior_gain,
                                                    float(np.float32(self._error_mean)))))
        if self.residual_gate is not None:
            scale *= gate_weight(self.residual_gate, float(np.float32(self._activity[1])))
        return scale, loop

    @property
    def block_settings(self) -> np.ndarray:
        """The settings array of :func:`residual_block` this env runs with."""
        return self._block_settings

    @property
    def correction_state(self) -> np.ndarray:
        """The reference correction's filter state (d, its rate) that :func:`residual_block` advances."""
        return self._d

    @property
    def last_base_command(self) -> float:
        """The base controller's command [V] of the last control period (before the residual)."""
        return float(self._scratch[0])

    @property
    def observation_fields(self) -> tuple[str, ...]:
        """The names of the observation's slots: the env's, then :data:`EXTRA_FIELDS` (then
        ``"error_mean"`` with ``error_mean_s`` > 0 and ``"error_activity"`` with ``error_activity_s`` > 0)."""
        extra = (EXTRA_FIELDS + ((ERROR_MEAN_FIELD,) if self.error_mean_s > 0.0 else ())
                 + ((ERROR_ACTIVITY_FIELD,) if self.error_activity_s > 0.0 else ()))
        return tuple(self.base_env.observation_fields) + extra

    def _observation(self, base_obs: np.ndarray) -> np.ndarray:
        _extend_observation(base_obs, self._u_base, self.u_scale, self.channel == "none",
                            self._prev_a, self._d, self.ref_amplitude, self.ref_omega, self._obs)
        n = len(self._obs) - (self._activity_slot >= 0)
        if self._log_error_slot >= 0:
            self._obs[n - 1] = self._error_mean
        if self._activity_slot >= 0:
            self._obs[n] = min(self._activity[1], OBS_LIMIT)
        return self._obs.copy()

    def _update_error_mean(self, base_obs: np.ndarray) -> None:
        if self._log_error_slot >= 0:
            self._error_mean += (self.agent_period / self.error_mean_s) * (
                float(base_obs[self._log_error_slot]) - self._error_mean)
        if self._activity_slot >= 0:
            g = self._activity
            f = float(base_obs[self._activity_slot])
            g[0] += (self.agent_period / self.error_activity_s) * (f - g[0])
            g[1] += (self.agent_period / self.error_activity_window_s) * (
                min(abs(g[0]), ACTIVITY_CAP) - g[1])

    def _reward_steps(self) -> tuple[int, int]:
        """The step indices (k_lo, k_hi) whose periods' rewards count: period k (ending at
        (k + 1) dt) counts when k_lo <= k + 1 <= k_hi."""
        if self.reward_window == "episode":
            return (0, 1 << 62)
        sc = self.base_env.scenario
        t0, t1 = sc.steady_window
        return (int(math.ceil(t0 / sc.control_period - 1e-9)), int(math.floor(t1 / sc.control_period + 1e-9)))

    def _rescaled_reward_sum(self, k0: int, n: int) -> float:
        """The sum of -log(1 + |e| / (c error_scale)) over the block's periods that count (the
        reward window), e the true error of each period (:attr:`last_block`'s first column)."""
        k = k0 + 1 + np.arange(n)
        counted = (k >= self._reward_k[0]) & (k <= self._reward_k[1])
        scale = self.reward_error_scales * self.base_env.scenario.error_scale
        return float(-np.log1p(np.abs(self._trace[:n, 0][counted]) / scale).sum())

    # ----------------------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        if self.base_env.family is not None:  # a new draw: the base controller of its nominal plant
            self.c1 = make_controller(self.base_controller, self.base_env.scenario)
        self.c1.reset()
        self._reward_k = self._reward_steps()
        if self.reward_baseline == "base":  # the base alone, from the state just reset
            self._shadow = _Shadow(CHANNEL_CODE[self.channel], self.base_controller,
                                   self.base_env)
        self._d[:] = 0.0
        self._prev_a = 0.0
        self._u_base = 0.0
        self._error_mean = 0.0
        self._activity[:] = 0.0
        return self._observation(obs), info

    def step(self, action: Any):
        a = clip_unit(action_value(action))
        applied = a
        if self.integral_prior_gain > 0.0 or self.residual_gate is not None:
            scale, loop = self.action_split()
            applied = clip_unit(scale * a + loop)
        env = self.base_env
        c = env.core
        normals = env.block_normals(self.hold)
        k0 = env.step_index
        held0 = self.c1.held_periods
        code, ctrl, settings = CHANNEL_CODE[self.channel], self.c1, self._block_settings
        if self.fallback is not None and (code == 2 or self.fallback[2] != 0.0):  # agents.supervisor's
            b, ctrl, brake = self.fallback
            code, settings = 3, (float(b), *settings[1:])
            if brake != 0.0:
                applied = float(brake)
        if self.object_base and code != 2:
            if code == 3:
                raise ValueError(f"the fallback seam (agents.supervisor) predicts with a compiled base; "
                                 f"base_controller = {self.base_controller!r} is not compiled")
            status, n, rsum, u, u_req = python_block(
                code, applied, self.hold, k0, c.model_args, c.episode_args, self._sim_args, normals,
                ctrl, settings, self._d, self._scratch, self._trace, self._reward_k)
        else:
            status, n, rsum, u, u_req = residual_block(
                code, applied, self.hold, k0, c.model_args, c.episode_args,
                self._sim_args, normals,
                (ctrl.params, ctrl.state, ctrl.nominal, ctrl.held), settings,
                self._d, self._scratch, self._trace, self._reward_k)
        if self.reward_error_scales != 1.0:  # the same periods, on the rescaled error
            rsum = self._rescaled_reward_sum(k0, n)
        if self._shadow is not None:
            rsum -= self._shadow.advance(n, k0, normals, self._block_settings, self._reward_k)
        # (true error [m], applied u [V], reference correction d [m] and its rate [m/s] that C1
        # tracked) of each period
        self.last_block = self._trace[:n]
        self._u_base = float(self._scratch[0])
        obs, reward, terminated, truncated, info = env.finish_periods(n, status, rsum, u, u_req,
                                                                      clip_unit(u_req / c.u_max))
        if self.action_penalty > 0.0:
            reward -= self.action_penalty * abs(a)
        if self.action_rate_penalty > 0.0:  # the change of the agent's own action since its last step
            reward -= self.action_rate_penalty * abs(a - self._prev_a)
        self._prev_a = a
        self._update_error_mean(obs)
        info["u_base"] = self._u_base
        info["reference_correction"] = float(self._d[0])
        # periods of this step in which the base controller saw a held (last finite) measurement
        info["measurement_held"] = self.c1.held_periods - held0
        return self._observation(obs), reward, terminated, truncated, info


CHANNEL_CODE = {"voltage": 0, "reference": 1, "none": 2}


class ResidualWrapper(gym.Wrapper):
    """A wrapper of a :class:`ResidualEnv` (directly or through other wrappers) that the evaluation
    loops read as the ResidualEnv itself: ``residual`` is that env, and ``base_env`` and
    ``last_block`` are its own (agents.supervisor, agents.reference_guard)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        e = env
        while not isinstance(e, ResidualEnv):
            if not isinstance(e, gym.Wrapper):
                raise TypeError(f"{type(self).__name__} wraps a ResidualEnv (or a wrapper of one), got "
                                f"{type(env).__name__}")
            e = e.env
        self.residual: ResidualEnv = e

    @property
    def base_env(self) -> HydroServoEnv:
        return self.residual.base_env

    @property
    def last_block(self) -> np.ndarray:
        return self.residual.last_block

    def episode_stats(self) -> dict[str, float]:
        """The wrapper's figures of the episode so far (none here; each wrapper names its own)."""
        return {}


def scaled_action(action: Any, k: float) -> Any:
    """``action`` times ``k`` (clipped to [-1, 1] first) as a float32 array of one, what the
    scaling wrappers (agents.reference_guard, agents.residual_scale) pass on. A malformed or
    non-finite action is returned as it came, for the env beneath (or the safety supervisor) to
    refuse or replace, as without the wrapper."""
    a = np.asarray(action, dtype=float).reshape(-1)
    if a.shape == (1,) and math.isfinite(a[0]):
        return np.array([k * clip_unit(action_value(action))], dtype=np.float32)
    return action


def check_error_activity(tau_s: float, window_s: float, agent_period: float | None = None
                         ) -> tuple[float, float]:
    """(error_activity_s, error_activity_window_s) as floats: 0 (none) or at least the agent period
    [s], and the window at least the agent period (at most 100 s each)."""
    tau = check_range("error_activity_s", tau_s, 0.0, 100.0)
    low = 0.0 if agent_period is None else agent_period
    window = check_range("error_activity_window_s", window_s, max(low, 1e-6), 100.0)
    if 0.0 < tau < low:
        raise ValueError(f"error_activity_s = {tau_s!r} s is outside the allowed range: 0 (none) or at "
                         f"least the agent period {low} s")
    return tau, window


def check_residual_gate(gate: Any, error_activity_s: float) -> tuple[float, float] | None:
    """``residual_gate`` as None or (h_lo, h_hi) with 0 <= h_lo < h_hi <= OBS_LIMIT; it needs the
    error-activity feature."""
    if gate is None:
        return None
    if isinstance(gate, str) or not isinstance(gate, tuple | list) or len(gate) != 2:
        raise ValueError(f"residual_gate = {gate!r} must be null or [h_lo, h_hi] with 0 <= h_lo < h_hi "
                         f"<= {OBS_LIMIT}")
    lo = check_range("residual_gate[0]", gate[0], 0.0, OBS_LIMIT)
    hi = check_range("residual_gate[1]", gate[1], 0.0, OBS_LIMIT)
    if not lo < hi:
        raise ValueError(f"residual_gate = {list(gate)!r} needs h_lo < h_hi (allowed: 0 <= h_lo < h_hi "
                         f"<= {OBS_LIMIT})")
    if error_activity_s == 0.0:
        raise ValueError(f"residual_gate = {list(gate)!r} acts on the error-activity feature: give "
                         "error_activity_s > 0 as well")
    return lo, hi


def gate_weight(gate: tuple[float, float], h: float) -> float:
    """The gate's w = clip((h - h_lo) / (h_hi - h_lo), 0, 1)."""
    lo, hi = gate
    return min(max((h - lo) / (hi - lo), 0.0), 1.0)


@njit
def _extend_observation(base, u_base, u_scale, no_base, prev_a, d, ref_amp, ref_w, out):
    """out = [base observation, symlog(u_C1 / s), previous action, d / D, dd / (D w)], clipped."""
    n = base.shape[0]
    for i in range(n):
        out[i] = base[i]
    out[n] = 0.0 if no_base else symlog(u_base / u_scale)
    out[n + 1] = prev_a
    out[n + 2] = d[0] / ref_amp
    out[n + 3] = d[1] / (ref_amp * ref_w)
    for i in range(n, n + N_EXTRA):
        out[i] = min(max(out[i], -OBS_LIMIT), OBS_LIMIT)


@njit
def shape_reference(target, w, margin_frac, dt, meas, dstate, shaped):
    """One control period of the reference channel: ``shaped`` (a copy of ``meas``) gets yd + d and
    its derivatives, d the filter state ``dstate`` = (d, dd/dt) after its projection onto the band
    that keeps yd + d at least margin_frac (F1 + F2) inside the bounds; the filter, driven toward
    ``target`` [m] (clipped to the band) at w [rad/s], then advances one period dt. Returns (d, dd/dt)
    as the base controller tracks them this period."""
    f1, f2, yd = meas[M_F1], meas[M_F2], meas[M_YD]
    m = margin_frac * (f1 + f2)
    lo = -f1 + m - yd  # the band of d that keeps yd + d at least m inside
    hi = f2 - m - yd
    target = min(max(target, lo), hi)
    d, dd = dstate[0], dstate[1]
    # the filter lags behind moving bounds: project its state onto the band, the rate onto the
    # edge's rate when pushing outward (dm/dt = margin_frac (dF1 + dF2))
    dm = margin_frac * (meas[M_DF1] + meas[M_DF2])
    if d < lo:
        d = lo
        dd = max(dd, -meas[M_DF1] + dm - meas[M_DYD])
    elif d > hi:
        d = hi
        dd = min(dd, meas[M_DF2] - dm - meas[M_DYD])
    ddd = w * w * (target - d) - 2.0 * w * dd
    shaped[M_YD] += d
    shaped[M_DYD] += dd
    shaped[M_DDYD] += ddd
    # semi-implicit Euler: stable for w dt < 2 (0.03 at 5 Hz and 1 ms)
    d_now, dd_now = d, dd
    dd += ddd * dt
    dstate[0] = d + dd * dt
    dstate[1] = dd
    return d_now, dd_now


@njit
def residual_block(channel, a, hold, k0, model_args, episode_args, sim_args, normals, c1_args, settings,
                   dstate, scratch, trace, reward_steps):
    """Advance ``hold`` control periods of C1 + residual on the env's arrays, in one compiled call.

    From step index k0, on ``tuple()`` of the env's KernelModel, EpisodeSpec and SimArrays (``env.sim``), with
    normals[j] for period j; c1_args = (params, state, nominal, held) of C1, settings = (authority [V],
    reference amplitude [m], filter frequency [rad/s], bound margin fraction). Stops early on a
    violation or at the episode's last period. Returns (status, periods done, reward sum, last
    applied u, last requested u); the reward sum holds the periods k with
    reward_steps[0] <= k + 1 <= reward_steps[1]. The same kernels as HydroServoEnv.step
    (control_step) and the batch rollouts (controller_step).
    """
    model, ep, s = KernelModel(*model_args), EpisodeSpec(*episode_args), SimArrays(*sim_args)
    cparams, cstate, nominal, held = c1_args
    authority, ref_amp, w, margin_frac = settings
    k_lo, k_hi = reward_steps
    x, meas, out, dt, u_max, k_end = s.x, s.meas, s.out, ep.dt, ep.u_max, ep.n_steps
    shaped = np.empty(meas.shape[0])
    status = STATUS_OK
    rsum = 0.0
    u = 0.0
    u_req = 0.0
    n = 0
    for j in range(hold):
        trace[j, 2] = trace[j, 3] = 0.0
        if channel == 2:
            u_base = 0.0
            u_req = a * u_max
        elif channel == 3:  # pure SAC blended with C1's command (agents.supervisor), b = settings[0]
            u_base = controller_step(KIND_C1, meas, nominal, cparams, cstate, dt, held)
            u_req = (1.0 - authority) * (a * u_max) + authority * u_base
        else:
            for i in range(meas.shape[0]):  # not shaped[:] = meas, whose shape check compiles
                shaped[i] = meas[i]        # numba's string formatting (3-5 s on a cold cache)
            if channel == 1:
                trace[j, 2], trace[j, 3] = shape_reference(a * ref_amp, w, margin_frac, dt, meas, dstate,
                                                           shaped)
            u_base = controller_step(KIND_C1, shaped, nominal, cparams, cstate, dt, held)
            u_req = u_base + (a * authority if channel == 0 else 0.0)
        u = saturate(u_req, u_max)
        scratch[0] = u_base
        status = control_step((k0 + j) * dt, u, model, SimArrays(x, s.work, normals[j], meas, out))
        if k_lo <= k0 + j + 1 <= k_hi:
            rsum += out[O_REWARD]
        trace[j, 0] = out[O_ERROR]
        trace[j, 1] = u
        n = j + 1
        if status != STATUS_OK:
            break
        if k0 + n >= k_end:
            break
    return status, n, rsum, u, u_req


def python_block(channel: int, a: float, hold: int, k0: int, model_args: tuple, episode_args: tuple,
                 sim_args: tuple, normals: np.ndarray, controller: Any, settings: tuple, dstate: np.ndarray,
                 scratch: np.ndarray, trace: np.ndarray, reward_steps: tuple[int, int]
                 ) -> tuple[int, int, float, float, float]:
    """:func:`residual_block` on the voltage (0) and reference (1) channels for a base that is a
    Python object, ``controller(meas) -> u`` with ``controller.applied(u)`` (the MPC): the same
    periods, the same reference shaping (:func:`shape_reference`) and plant kernel, the same returns
    and trace, with the base called once per period from Python. In a period where the residual
    changed the base's command, the base is told the command the plant received (its estimator
    predicts with it). Given a compiled law as an
    object (ScriptedController, whose ``applied`` does nothing) it gives residual_block's results bit
    for bit (tests/test_residual_object_base.py)."""
    if channel not in (0, 1):
        raise ValueError(f"channel = {channel!r}: python_block runs the voltage (0) and reference (1) "
                         "channels")
    dt, n_steps, u_max = episode_args[0], episode_args[1], episode_args[2]
    authority, ref_amp, w, margin_frac = settings
    k_lo, k_hi = reward_steps
    x, work, _, meas, out = sim_args
    shaped = np.empty(meas.shape[0])
    status, n, rsum, u, u_req = STATUS_OK, 0, 0.0, 0.0, 0.0
    for j in range(hold):
        shaped[:] = meas
        d = dd = 0.0
        if channel == 1:
            d, dd = shape_reference(a * ref_amp, w, margin_frac, dt, meas, dstate, shaped)
        u_base = float(controller(shaped))
        u_req = u_base + (a * authority if channel == 0 else 0.0)
        u = float(saturate(u_req, u_max))
        if u_req != u_base:  # the residual changed the base's command (a = 0: the base alone, bit for bit)
            controller.applied(u)
        scratch[0] = u_base
        status = step_sim((k0 + j) * dt, u, *model_args, x, work, normals[j], meas, out)
        if k_lo <= k0 + j + 1 <= k_hi:
            rsum += out[O_REWARD]
        trace[j, 0], trace[j, 1], trace[j, 2], trace[j, 3] = out[O_ERROR], u, d, dd
        n = j + 1
        if status != STATUS_OK or k0 + n >= n_steps:
            break
    return int(status), n, rsum, u, u_req


class _Shadow:
    """The base controller alone on a copy of an env's plant, advanced in step with it on the same
    normals: the reward baseline of ``reward_baseline="base"``."""

    def __init__(self, channel: int, base_controller: str, env: HydroServoEnv) -> None:
        self.channel = channel  # the wrapper's, so a = 0 here is the wrapper at a = 0, bit for bit
        self.controller = make_controller(base_controller, env.scenario)
        self.controller.reset()
        self.env = env
        self.sim_args = tuple(np.array(a, copy=True) for a in env.sim)
        self.d = np.zeros(2)
        self.scratch = np.zeros(1)
        self.trace = np.zeros((0, 4))
        self.alive = True

    def advance(self, n: int, k0: int, normals: np.ndarray, settings: tuple, reward_steps: tuple[int, int]
                ) -> float:
        """n periods from step index k0 with a = 0; the reward sum (0 once the shadow has left the
        bounds)."""
        if not self.alive:
            return 0.0
        if self.trace.shape[0] < n:
            self.trace = np.zeros((n, 4))
        c, ctrl = self.env.core, self.controller
        status, _, rsum, _, _ = residual_block(
            self.channel, 0.0, n, k0, c.model_args, c.episode_args, self.sim_args, normals,
            (ctrl.params, ctrl.state, ctrl.nominal, ctrl.held), settings, self.d, self.scratch, self.trace,
            reward_steps)
        self.alive = status == STATUS_OK
        return rsum


def make_residual_env(scenario: str | Scenario = "example3", channel: str = "voltage",
                      agent_period: float = 0.01, residual_kwargs: dict[str, Any] | None = None,
                      **env_kwargs: Any) -> ResidualEnv:
    """``gym.make("HydroServo-v0", scenario=..., **env_kwargs)`` wrapped in a ResidualEnv."""
    env = gym.make("HydroServo-v0", scenario=scenario, **env_kwargs)
    return ResidualEnv(env, channel=channel, agent_period=agent_period, **(residual_kwargs or {}))
