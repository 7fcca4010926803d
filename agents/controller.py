"""One interface for every scripted controller: ``reset()``, then one call per control period
from the 12-vector SI measurement (``hydro_env.measurement``) to a voltage.

The laws are compiled kernels with one signature, ``step(meas, nominal, params, state, dt) -> u``,
selected by an integer kind in :func:`controller_step`; the same kernel runs in the environment
(through :class:`ScriptedController`) and in the batch rollouts (``agents.rollout``).

Adding a controller is one :data:`REGISTRY` entry: its law's kind, its gains' dataclass and the
factory of its gains. A controller with a law of its own also needs its kind in ``KIND_*`` and one
branch in :func:`controller_step` (compiled dispatch cannot read a table), right above the registry.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.c1 import (
    N_C1_STATE,
    C1Params,
    c1_aw_params,
    c1_params,
    c1_step,
    c3_params,
    c4_params,
    c5_params,
)
from agents.c2 import N_C2_STATE, C2Params, c2_step
from agents.mpc import N_MPC_STATE, MPCController, MPCParams, adaptive_params, mpc_params, oracle_params
from agents.pid import N_PID_STATE, PIDParams, pid_step
from hydro_env.jit import njit
from hydro_env.measurement import N_MEAS, measurement_finite
from hydro_env.scenario import Scenario
from hydro_env.scenarios import make_scenario
from hydro_env.validation import check_choice, check_keywords, field_names

KIND_C1, KIND_C2, KIND_PID, KIND_ZERO = range(4)
KIND_OBJECT = -1  # a controller implemented as a Python object (ControllerEntry.factory), e.g. the MPC


@njit
def controller_step(kind, meas, nom, params, state, dt, held):
    """One period of law ``kind``. ``held`` (N_MEAS + 1, see :func:`new_held`) keeps each channel's
    last finite value and, in its last slot, the count of periods that used a held value."""
    # a sensor dropout (a NaN or inf entry): the model-based laws see that channel's last finite
    # value, so their filter states stay finite; with no finite value yet they command 0 V and hold
    # their states. A finite measurement goes to the law as it is (bit for bit the unguarded law).
    # The PID keeps its own handling (its integral).
    if kind != KIND_PID:
        if measurement_finite(meas):
            for i in range(N_MEAS):
                held[i] = meas[i]
        else:
            for i in range(N_MEAS):
                if math.isfinite(meas[i]):
                    held[i] = meas[i]
            if not measurement_finite(held):
                return 0.0
            held[N_MEAS] += 1.0
            meas = held[:N_MEAS]
    if kind == KIND_C1:
        return c1_step(meas, nom, params, state, dt)
    if kind == KIND_C2:
        return c2_step(meas, nom, params, state, dt)
    if kind == KIND_PID:
        return pid_step(meas, nom, params, state, dt)
    return 0.0


def new_held() -> np.ndarray:
    """The hold array of :func:`controller_step` after a reset: no finite value seen, no period held."""
    held = np.full(N_MEAS + 1, np.nan)
    held[N_MEAS] = 0.0
    return held


@dataclass(frozen=True)
class ControllerEntry:
    """One scripted controller: the law that runs it and how its gains are made."""

    kind: int                                   # the law controller_step runs, a KIND_*
    settings: type | None                       # the gains' dataclass; its fields are the keywords
    make: Callable[..., Any] | None             # keywords -> a settings instance (with to_array())
    n_state: int                                # length of the law's state array
    scenario_gains: Callable[[Scenario], dict[str, Any]] | None = None  # defaults from the scenario
    # (name, scenario, settings) -> a controller object (reset(), __call__(meas), state), for a law
    # that is not a compiled kernel; kind is then KIND_OBJECT
    factory: Callable[[str, Scenario, Any], Any] | None = None


def _saturation_gains(sc: Scenario) -> dict[str, Any]:
    """C1-AW is told the scenario's saturation unless a gain says otherwise."""
    return {"u_sat": sc.u_max}


def _input_limit(sc: Scenario) -> dict[str, Any]:
    """The MPC's input bound is the scenario's saturation unless a setting says otherwise."""
    return {"u_limit": sc.u_max}


def _mpc(name: str, sc: Scenario, cfg: MPCParams) -> MPCController:
    """The MPC on the nominal plant without friction and with its own valve lag setting (the
    scenario's fidelity options are not told), C1-AW as the fallback; with ``valve_bank_hz``, one
    such model per member of the bank."""
    def model(valve_hz: float) -> np.ndarray:
        return sc.plant.replace(valve_bandwidth_hz=valve_hz, coulomb_force=0.0, stribeck_force=0.0,
                                viscous_friction=0.0).to_array()

    bank = np.stack([model(f) for f in cfg.valve_bank_hz]) if cfg.valve_bank_hz else None
    return MPCController(name, KIND_OBJECT, cfg, model(cfg.valve_bandwidth_hz), sc.disturbance.to_array(),
                         False, sc.control_period, sc.plant.to_array(), make_controller("C1-AW", sc),
                         bank=bank)


def _mpc_oracle(name: str, sc: Scenario, cfg: MPCParams) -> MPCController:
    """The MPC told the condition's true plant and disturbance signals: a reference, not deployable."""
    if cfg.valve_bank_hz:
        raise ValueError(f"valve_bank_hz = {cfg.valve_bank_hz} for {name}: the oracle is told the valve; "
                         "allowed: ()")
    return MPCController(name, KIND_OBJECT, cfg, sc.true_plant.to_array(), sc.disturbance.to_array(), True,
                         sc.control_period, sc.plant.to_array(), make_controller("C1-AW", sc), oracle=True)


REGISTRY: dict[str, ControllerEntry] = {
    "C1": ControllerEntry(KIND_C1, C1Params, c1_params, N_C1_STATE),
    "C2": ControllerEntry(KIND_C2, C2Params, C2Params, N_C2_STATE),
    "C3": ControllerEntry(KIND_C1, C1Params, c3_params, N_C1_STATE),
    "C4": ControllerEntry(KIND_C1, C1Params, c4_params, N_C1_STATE),
    "C5": ControllerEntry(KIND_C1, C1Params, c5_params, N_C1_STATE),
    "PID": ControllerEntry(KIND_PID, PIDParams, PIDParams, N_PID_STATE),
    "zero": ControllerEntry(KIND_ZERO, None, None, 1),
    "C1-AW": ControllerEntry(KIND_C1, C1Params, c1_aw_params, N_C1_STATE, _saturation_gains),
    "MPC": ControllerEntry(KIND_OBJECT, MPCParams, mpc_params, N_MPC_STATE, _input_limit, _mpc),
    "MPC-adaptive": ControllerEntry(KIND_OBJECT, MPCParams, adaptive_params, N_MPC_STATE, _input_limit, _mpc),
    "MPC-oracle": ControllerEntry(KIND_OBJECT, MPCParams, oracle_params, N_MPC_STATE, _input_limit,
                                  _mpc_oracle),
}
CONTROLLERS = tuple(REGISTRY)
# the base controllers a residual agent or ILC builds on (both run the C1 kernel, KIND_C1)
BASES = ("C1", "C1-AW")
# the base controllers a residual agent builds on: the compiled ones, and the MPCs (Python objects,
# called once per period by agents.residual.python_block and told the command the plant received)
RESIDUAL_BASES = (*BASES, "MPC", "MPC-adaptive")


class ScriptedController:
    """A compiled control law with its parameters and state.

    ``controller(meas)`` returns the (unsaturated) voltage for this period and advances the state;
    ``reset()`` clears it. ``nominal`` is the plant array the law may use: always the scenario's
    nominal plant, never the true one when a mismatch is on.
    """

    def __init__(self, name: str, kind: int, params: np.ndarray, n_state: int,
                 nominal: np.ndarray, dt: float, config: object = None) -> None:
        self.name = name
        self.kind = kind
        self.params = np.ascontiguousarray(params, dtype=np.float64)
        self.state = np.zeros(n_state)
        self.nominal = np.ascontiguousarray(nominal, dtype=np.float64)
        self.dt = float(dt)
        self.config = config
        self.held = new_held()

    def reset(self) -> None:
        self.state[:] = 0.0
        self.held[:] = new_held()

    @property
    def held_periods(self) -> int:
        """Periods since the reset in which a non-finite measurement channel was replaced by its
        last finite value (model-based laws only)."""
        return int(self.held[N_MEAS])

    def __call__(self, meas: np.ndarray) -> float:
        return controller_step(self.kind, meas, self.nominal, self.params, self.state, self.dt, self.held)

    def applied(self, u: float) -> None:
        """The command [V] the plant received this period, for a law that predicts with it (the
        MPC's estimator); the compiled laws do not (C1-AW models its saturation itself)."""

    def __repr__(self) -> str:
        return f"ScriptedController({self.name!r})"


def make_controller(name: str, scenario: str | Scenario = "example1", **gains: object
                    ) -> ScriptedController | MPCController:
    """``name`` in CONTROLLERS, for the scenario's nominal plant and control period.

    Keywords override the controller's parameters (the fields of its REGISTRY entry's settings:
    C1Params, C2Params, PIDParams or MPCParams). An entry with a factory gives its object (the MPC).
    """
    entry = REGISTRY[check_choice("controller", name, tuple(REGISTRY))]
    check_keywords(f"{name} gain", gains, field_names(entry.settings) if entry.settings else [])
    sc = make_scenario(scenario)  # a name or a Scenario; anything else is refused, naming the choices
    nom, dt = sc.plant.to_array(), sc.control_period
    if entry.make is None:
        return ScriptedController(name, entry.kind, np.zeros(1), entry.n_state, nom, dt, None)
    if entry.scenario_gains is not None:
        gains = {**entry.scenario_gains(sc), **gains}
    cfg = entry.make(**gains)
    if not isinstance(cfg, entry.settings):
        raise TypeError(f"REGISTRY[{name!r}].make returned {type(cfg).__name__}, "
                        f"not {entry.settings.__name__}")
    if entry.factory is not None:
        return entry.factory(name, sc, cfg)
    return ScriptedController(name, entry.kind, cfg.to_array(), entry.n_state, nom, dt, cfg)
