"""HydroServo-v0: a valve-controlled hydraulic cylinder tracking a reference inside moving bounds."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from hydro_env.constraint import bound_margin
from hydro_env.core import O_ERROR, O_MARGIN, O_REWARD, CoreArrays, SimArrays, new_sim, observe_sim, step_sim
from hydro_env.dynamics import X_Y
from hydro_env.families import get_family
from hydro_env.family import FamilyMixture, ScenarioFamily, scenario_from_draw
from hydro_env.measurement import M_F1, M_F2, M_YD, MEASUREMENT_FIELDS
from hydro_env.observation import (
    N_OBS,
    OBS_LIMIT,
    OBSERVATION_LAYOUTS,
    deployable_scales,
    layout_index,
    learner_observation,
)
from hydro_env.saturation import clip_unit
from hydro_env.scenario import Scenario
from hydro_env.scenarios import make_scenario
from hydro_env.termination import end_of_period, termination_name
from hydro_env.validation import check_choice


def validate_action(action: Any, n: int | None = None) -> np.ndarray:
    """The action as a float64 array of shape (1,) (or (n, 1)); clear errors for bad input."""
    arr = np.asarray(action)
    if arr.dtype.kind not in "fiu" and arr.dtype != np.bool_:
        raise TypeError(f"action must be a real number array, got dtype {arr.dtype} ({action!r})")
    arr = arr.astype(np.float64, copy=False)
    want = (1,) if n is None else (n, 1)
    if arr.shape != want:
        if n is not None and arr.shape == (n,):
            arr = arr.reshape(n, 1)
        else:  # a scalar too: the action space is Box(shape=(1,)), as the README says
            hint = f", e.g. np.array([{float(arr)!r}])" if arr.shape == () and n is None else ""
            raise ValueError(f"action has shape {arr.shape}; expected {want}{hint}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"action contains NaN or inf: {action!r}; allowed range [-1, 1] "
                         "(values outside are saturated)")
    return arr


def action_value(action: Any) -> float:
    """The scalar action as a float, validated like :func:`validate_action`.

    Fast path (saves ~3 us a step) for the common case, a float ndarray of shape (1,).
    """
    if type(action) is np.ndarray and action.shape == (1,) and action.dtype.kind == "f":
        a = float(action[0])
        if math.isfinite(a):
            return a
    return float(validate_action(action)[0])


class HydroServoEnv(gym.Env):
    """Valve-controlled hydraulic cylinder with time-varying output constraints.

    ## Description

    A servo valve drives a hydraulic cylinder whose position y must track a reference yd(t) while
    staying inside time-varying bounds, -F1(t) < y < F2(t). The plant is the paper's (Li, Yao, Yang,
    *Actuators* 2026, 15, 238, eqs. 1-8, Table 1 as defaults): position, velocity and both chamber
    pressures, square-root orifice flow, the scenario's time-varying parameters, disturbances and
    sensor noise. One `step` is one control period (1 ms by default) of zero-order-hold valve voltage,
    integrated by RK4 sub-steps (0.1 ms). Pressures stay in [Pr, Ps] and the stroke has inelastic end
    stops, so chamber volumes stay positive. Fidelity options beyond the paper, off in its scenarios:
    servo-valve lag, Coulomb, Stribeck and viscous friction, a mismatch between the true plant and
    the nominal parameters the model-based controllers get, and sensor quantisation (the scenarios
    and the choices the paper leaves open: `docs/design.md`).

    ## Action Space

    `Box(-1, 1, (1,), float32)`: the valve voltage over `u_max` (10 V by default). Values outside
    [-1, 1] are saturated and reported (`info["saturated"]`, `info["u_requested"]`); NaN or inf
    raise `ValueError`, as do a wrong shape and a non-numeric dtype (`TypeError`).

    ## Observation Space

    `Box(-20, 20, (14,), float32)`: order-one features of the noisy measurement, in the order of
    `hydro_env.observation.OBS_FIELDS`: the symlog-scaled error and error rate, the position, the
    reference and its two derivatives, the margins to both bounds, both chamber pressures, the
    reference's phase (sine and cosine), the time, and the previous action. With
    `observation="deployable"`: `Box(-20, 20, (11,), float32)`, without the phase and the time and
    with fixed reference scales (1 cm at pi rad/s), so one feature means one physical quantity on
    every scenario of a family. `observation_fields` names the slots. Scripted controllers read the
    raw SI measurement instead, `env.unwrapped.measurement` (noisy y, v, P1, P2, then yd, dyd, ddyd,
    F1, dF1, F2, dF2, t; layout `MEASUREMENT_FIELDS`).

    ## Rewards

    `-log(1 + |y - yd| / error_scale)` per step, on the true position error: 0 when exact, about -0.7
    at one error scale (0.1 mm in Example 3). Leaving the bounds adds `-termination_penalty` (100 by
    default) once.

    ## Starting State

    The scenario's initial state: y0 (0 m in Example 3), v0 = 0 and both chambers at (Ps + Pr) / 2,
    unless the scenario sets them; `reset(options={"y0": 0.2})` starts from another position. The
    seed of `reset` draws the measurement noise. With a `family`, each reset draws a new scenario
    (start, reference, noise, plant) from the generator just seeded: the same seed gives the same
    draw.

    ## Episode End

    `terminated` when y <= -F1(t) or y >= F2(t) (`info["termination"] == "constraint"`) or on a
    numerical failure (`"numerical"`: the last finite state is kept, so no NaN leaves the env);
    `truncated` at the scenario's duration (`"time"`; 10 s in Example 3).

    ## Arguments

    - `scenario`: a name of `hydro_env.scenarios.SCENARIOS` (`"example3"` by default) or a
      `Scenario`.
    - `family`: instead of `scenario`, a name of `hydro_env.families.FAMILIES` (e.g.
      `"mismatch-random"`), a `ScenarioFamily` or a `FamilyMixture`; `scenario` is then the draw
      and the reset info's `"scenario"` its record.
    - `observation`: a layout of `hydro_env.observation.OBSERVATION_LAYOUTS`, `"full"` (the default)
      or `"deployable"`.
    - `render_mode`: `None` or `"rgb_array"` (y, yd, the bounds and u of the episode so far).
    - Any scenario, plant, mismatch, disturbance or noise field as a keyword
      (`Scenario.accepted_overrides()`), applied on top of each draw of a family:
      `gym.make("HydroServo-v0", scenario="example3", sigma_y=0.0, coulomb_force=50.0)`.

    Every value is checked once at construction; a wrong one raises `ValueError` naming the field,
    the value and the allowed range.

    ## Info

    Every step: `error` (true y - yd, m), `u` (applied voltage, V), `u_requested` (V),
    `saturated` (bool), `t` (s), `margin` (distance to the nearer bound, m), and `termination` on the
    last step.

    ## For wrappers

    The public seam (nothing outside `hydro_env` touches an underscored attribute): `sim` (the
    live simulation arrays, `hydro_env.core.SimArrays`), `step_index`, `block_normals` and
    `finish_periods` let a compiled caller advance the env itself (`agents.residual` does).

    ## Version History

    - v0: initial version. The observation's layout is named by `hydro_env.observation.OBS_FIELDS`,
      which trained runs record and check on loading, the raw measurement's by `MEASUREMENT_FIELDS`.
      A change of either, of the dynamics or of the reward that changes results makes a new version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, scenario: str | Scenario | None = None, render_mode: str | None = None,
                 family: str | ScenarioFamily | FamilyMixture | None = None, observation: str = "full",
                 **overrides: Any) -> None:
        super().__init__()
        self.family: ScenarioFamily | FamilyMixture | None = None
        self._family_overrides = dict(overrides)
        if family is not None:
            if scenario is not None:
                raise ValueError(f"scenario = {scenario!r} and family = {family!r} exclude each other: "
                                 "a family draws its scenarios from its base")
            self.family = family if isinstance(family, ScenarioFamily | FamilyMixture) else get_family(family)
            scenario = self.family.base_scenario
        self.scenario: Scenario = make_scenario("example3" if scenario is None else scenario, **overrides)
        self.render_mode = check_choice("render_mode", render_mode, [None, "rgb_array"])
        self.core = CoreArrays.from_scenario(self.scenario)
        self.observation_layout = check_choice("observation", observation, OBSERVATION_LAYOUTS)
        self._obs_index = layout_index(self.observation_layout)
        self._obs_scales = self._layout_scales()
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Box(-OBS_LIMIT, OBS_LIMIT, shape=(len(self.observation_fields),),
                                            dtype=np.float32)
        self._sim = new_sim(self.core.x0)
        self._sim_args = tuple(self._sim)  # the same arrays, as the kernels take them from Python
        # and under short names: a named-tuple attribute costs a lookup on every step
        self._meas, self._out, self._normals = self._sim.meas, self._sim.out, self._sim.normals
        self._step_args = (*self.core.model_args, *self._sim)  # step_sim's flat arguments
        self._obs = np.zeros(N_OBS)
        self._k = 0
        self._prev_action = 0.0
        self._done = True
        self._episodes = 0
        self._history: list[tuple[float, ...]] = []

    # ------------------------------------------------------------------ the documented interface
    @property
    def measurement(self) -> np.ndarray:
        """The raw noisy measurement in SI units (a copy); layout ``MEASUREMENT_FIELDS``."""
        return self._sim.meas.copy()

    @property
    def true_state(self) -> np.ndarray:
        """[y (m), v (m/s), P1 (Pa), P2 (Pa), valve command (V)] of the true plant (a copy)."""
        return self._sim.x.copy()

    @property
    def time(self) -> float:
        """Simulated time [s] of the current measurement."""
        return self._k * self.core.dt

    @property
    def sim(self) -> SimArrays:
        """The live simulation arrays (not copies): read them freely; write them only through the
        kernels of :mod:`hydro_env.core`, then book the periods with :meth:`finish_periods`."""
        return self._sim

    @property
    def step_index(self) -> int:
        """Control periods done in this episode (the time is ``step_index * core.dt``)."""
        return self._k

    @property
    def episode_count(self) -> int:
        """Episodes begun, i.e. reset() calls since construction: a stateful policy (such as
        agents.policy.ScriptedPolicy) resets itself when this changes."""
        return self._episodes

    measurement_fields = MEASUREMENT_FIELDS

    @property
    def observation_fields(self) -> tuple[str, ...]:
        """The names of the observation's slots (the layout's fields)."""
        return OBSERVATION_LAYOUTS[self.observation_layout]

    @property
    def observation_scales(self) -> np.ndarray:
        """The scales the observation divides by (a copy; layout OBS_SCALE_FIELDS): the current
        scenario's, with the reference's fixed in the "deployable" layout."""
        return self._obs_scales.copy()

    def _layout_scales(self) -> np.ndarray:
        s = self.core.obs_scales
        return deployable_scales(s) if self.observation_layout == "deployable" else s

    # ------------------------------------------------------------------ gymnasium API
    def _draw_normals(self) -> None:
        if self.core.noisy:
            self.np_random.standard_normal(out=self._normals)  # = standard_normal(4), no copy

    def set_family(self, family: ScenarioFamily | FamilyMixture) -> None:
        """Draw from ``family`` from the next reset on (a curriculum's seam: ``hydro_env.curriculum``).
        Only a family env takes one, and only a family of the same base scenario, so that the spaces
        and the observation's scales stay those the env was built with."""
        if self.family is None:
            raise ValueError("set_family: this environment was built on one scenario, not a family; "
                             "build it with family=... to change its family")
        if not isinstance(family, ScenarioFamily | FamilyMixture):
            raise TypeError(f"set_family takes a ScenarioFamily or FamilyMixture, got {family!r}")
        if family.base_scenario.name != self.family.base_scenario.name:
            raise ValueError(f"set_family: family {family.name!r} has base scenario "
                             f"{family.base_scenario.name!r}, this environment's is "
                             f"{self.family.base_scenario.name!r}")
        self.family = family

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        y0 = options.pop("y0", None)
        if options:
            raise TypeError(f"unknown reset option(s) {sorted(options)}; accepted: ['y0']")
        draw = None
        if self.family is not None:  # the draw first, then the noise, from the generator just seeded
            draw = self.family.draw(self.np_random)
            self.scenario = scenario_from_draw(draw).with_overrides(**self._family_overrides)
            self.core = CoreArrays.from_scenario(self.scenario)
            self._step_args = (*self.core.model_args, *self._sim)
            self._obs_scales = self._layout_scales()
        core = self.core if y0 is None else CoreArrays.from_scenario(self.scenario, y0=y0)
        sim = self._sim
        sim.x[:] = core.x0
        self._k = 0
        self._episodes += 1
        self._prev_action = 0.0
        self._done = False
        self._draw_normals()
        observe_sim(0.0, self.core.model_args, self._sim_args)
        y, m = sim.x[X_Y], sim.meas
        self._history = [(0.0, float(y), float(m[M_YD]), float(m[M_F1]), float(m[M_F2]), 0.0)
                         ] if self.render_mode else []
        info = {"t": 0.0, "error": float(y - m[M_YD]), "margin": float(bound_margin(y, m[M_F1], m[M_F2]))}
        if draw is not None:
            info["scenario"] = draw
        return self._observation(), info

    def _observation(self) -> np.ndarray:
        learner_observation(self._meas, self._prev_action, self._obs_scales, self._obs)
        if self._obs_index is None:
            return self._obs.astype(np.float32)
        return self._obs[self._obs_index].astype(np.float32)

    def step(self, action: Any):
        if self._done:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        a = action_value(action)
        a_sat = clip_unit(a)
        c = self.core
        u = a_sat * c.u_max
        self._draw_normals()
        status = step_sim(self._k * c.dt, u, *self._step_args)
        return self.finish_periods(1, status, float(self._out[O_REWARD]), u, a * c.u_max, a_sat)

    # ------------------------------------------------------------------ for fused callers
    def block_normals(self, n: int) -> np.ndarray:
        """Standard normals for the next n periods, drawn exactly as n calls of step() would."""
        if self.core.noisy:
            return self.np_random.standard_normal((n, 4))
        return np.zeros((n, 4))

    def finish_periods(self, n: int, status: int, reward_sum: float, u: float, u_requested: float,
                       action: float):
        """Book-keeping after n control periods were advanced on :attr:`sim` (by step() or by a
        compiled caller such as agents.residual): time, episode end, penalty, info, observation.

        ``u`` and ``u_requested`` [V] are the last period's applied and requested voltages,
        ``action`` the applied one over u_max in [-1, 1] (the observation's previous action). The
        reward returned is reward_sum / n (the mean per period), penalty included on a termination.
        """
        if self._done:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        c, out = self.core, self._out
        self._k += n
        self._prev_action = action
        reward, terminated, truncated = end_of_period(status, self._k, c.n_steps, reward_sum / n,
                                                      c.penalty)
        info = {"error": float(out[O_ERROR]), "u": u, "u_requested": u_requested,
                "saturated": u != u_requested, "t": self._k * c.dt,
                "margin": float(out[O_MARGIN])}
        self._done = terminated or truncated
        if self._done:
            info["termination"] = termination_name(status, truncated)
        if self.render_mode:
            m = self._sim.meas
            self._history.append((info["t"], float(self._sim.x[X_Y]), float(m[M_YD]), float(m[M_F1]),
                                  float(m[M_F2]), u))
        return self._observation(), reward, terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from hydro_env.render import render_history
        return render_history(np.array(self._history), self.scenario.name)
