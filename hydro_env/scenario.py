"""A scenario: everything that defines one closed-loop experiment except the controller.

The nominal ``plant`` is what model-based controllers are given; the true plant that is simulated is
``mismatch.apply(plant)`` (identical when the mismatch is exact, as in the paper) and carries the
fidelity options (valve lag, friction). Keywords of :meth:`Scenario.with_overrides` address any field
of the scenario, its plant, mismatch (``mismatch_*``), disturbance and sensor noise by name.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field

from hydro_env.bounds import OutputBounds, SineBound, check_bounds_inside
from hydro_env.disturbance import Disturbance
from hydro_env.noise import SensorNoise
from hydro_env.params import Mismatch, PlantParams
from hydro_env.reference import Reference, check_reference_inside
from hydro_env.reward import ERROR_SCALE_RANGE_M
from hydro_env.validation import check_fields, check_keywords, check_range

# the largest input saturation [V]: five orders above the valves' (10 V in every scenario here), so
# that a typo such as 1e300 is refused instead of reaching the kernels
U_MAX_LIMIT_V = 1e6


@dataclass(frozen=True)
class Scenario:
    """One experiment. Times in s, lengths in m, pressures in Pa, voltages in V.

    y0, v0, p1_0, p2_0: initial state (p*_0 = None: both chambers at (Ps + Pr)/2, i.e. x3(0) = 0).
    duration: episode length; control_period: zero-order-hold period of the command; substep: the
    RK4 step (must divide control_period); u_max: input saturation +-u_max; error_scale: the tracking
    error that the reward and the observation are scaled by; steady_window: (t0, t1) over which the
    paper's indices are taken; termination_penalty: reward added once when the bounds are left.
    """

    name: str
    reference: Reference
    bounds: OutputBounds
    plant: PlantParams = field(default_factory=PlantParams)
    mismatch: Mismatch = field(default_factory=Mismatch)
    disturbance: Disturbance = field(default_factory=Disturbance)
    noise: SensorNoise = field(default_factory=SensorNoise)
    y0: float = 0.0
    v0: float = 0.0
    p1_0: float | None = None
    p2_0: float | None = None
    duration: float = 10.0
    control_period: float = 1e-3
    substep: float = 1e-4
    u_max: float = 10.0
    error_scale: float = 1e-3
    steady_window: tuple[float, float] = (2.0, 10.0)
    termination_penalty: float = 100.0
    description: str = ""

    def __post_init__(self) -> None:
        check_fields(self)  # every field's type, components included (plant=None, bounds="x", ...)
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        set_("control_period", check_range("control_period", self.control_period, 1e-5, 0.1))
        set_("substep", check_range("substep", self.substep, 1e-6, self.control_period))
        ratio = self.control_period / self.substep
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ValueError(
                f"substep = {self.substep!r} does not divide control_period = {self.control_period!r}; "
                f"allowed: control_period / k for an integer k >= 1")
        set_("duration", check_range("duration", self.duration, self.control_period, 3600.0))
        # RK4 is stable on the valve lag's real eigenvalue -2 pi f only for 2 pi f h < 2.785; keep a margin.
        f_valve = self.true_plant.valve_bandwidth_hz
        if f_valve > 0.0 and 2.0 * math.pi * f_valve * self.substep > 2.0:
            raise ValueError(
                f"valve_bandwidth_hz = {f_valve!r} is too high for substep = {self.substep!r}: RK4 needs "
                f"2 pi f substep <= 2, i.e. substep <= {2.0 / (2.0 * math.pi * f_valve):.3g} s "
                f"or valve_bandwidth_hz <= {2.0 / (2.0 * math.pi * self.substep):.4g}")
        set_("u_max", check_range("u_max", self.u_max, 0.0, U_MAX_LIMIT_V, low_open=True))
        set_("error_scale", check_range("error_scale", self.error_scale, *ERROR_SCALE_RANGE_M))
        set_("termination_penalty", check_range("termination_penalty", self.termination_penalty,
                                                0.0, 1e6))
        t0, t1 = (float(v) for v in self.steady_window)
        check_range("steady_window[0]", t0, 0.0, self.duration, high_open=True)
        check_range("steady_window[1]", t1, t0, self.duration, low_open=True)
        set_("steady_window", (t0, t1))
        true_plant = self.true_plant
        check_bounds_inside(self.bounds, true_plant.stroke)
        # a reference outside the bounds is an infeasible task: refuse it before any episode
        check_reference_inside(self.reference, self.bounds, self.duration)
        f1, _, f2, _ = self.bounds(0.0)
        set_("y0", check_range("y0", self.y0, -f1, f2, low_open=True, high_open=True))
        set_("v0", check_range("v0", self.v0, -10.0, 10.0))
        pr, ps = self.plant.return_pressure, self.plant.supply_pressure
        for name in ("p1_0", "p2_0"):
            if getattr(self, name) is not None:
                set_(name, check_range(name, getattr(self, name), pr, ps))

    @property
    def initial_state(self) -> tuple[float, float, float, float]:
        """(y0, v0, P1(0), P2(0)); unset pressures are (Ps + Pr)/2 of the true plant."""
        tp = self.true_plant
        mid = (tp.supply_pressure + tp.return_pressure) / 2.0
        p1 = mid if self.p1_0 is None else self.p1_0
        p2 = mid if self.p2_0 is None else self.p2_0
        return self.y0, self.v0, p1, p2

    @functools.cached_property
    def true_plant(self) -> PlantParams:
        """The plant the simulation integrates: the nominal one with the mismatch applied (built
        and validated once per scenario; a frozen dataclass can cache it, fields being fixed)."""
        return self.mismatch.apply(self.plant)

    @property
    def n_steps(self) -> int:
        return int(round(self.duration / self.control_period))

    @property
    def n_substeps(self) -> int:
        return int(round(self.control_period / self.substep))

    @property
    def y_scale(self) -> float:
        return self.bounds.max_extent

    # ----------------------------------------------------------------------------- overrides
    def with_overrides(self, **kw: object) -> Scenario:
        """A copy with fields replaced by keyword; unknown keywords raise, listing accepted ones.

        A ``duration`` override without ``steady_window`` clips the steady window to the new duration
        (its start moves to 0 if it no longer fits), so ``duration=0.2`` alone is accepted.
        """
        if not kw:
            return self
        top, groups = _override_names()
        check_keywords("scenario", kw, set(top).union(*groups.values()))
        changes: dict[str, object] = {k: v for k, v in kw.items() if k in top}
        if "duration" in kw and "steady_window" not in kw:
            # A shorter episode keeps the steady window's start where it fits, else starts it at 0.
            d = check_range("duration", kw["duration"], 0.0, 3600.0, low_open=True)
            t0, t1 = self.steady_window
            t1 = min(t1, d)
            changes["steady_window"] = (t0 if t0 < t1 else 0.0, t1)
        for group, names in groups.items():
            sub = {names[k]: v for k, v in kw.items() if k in names and k not in top}
            if sub:
                base = changes.get(group, getattr(self, group))
                changes[group] = dataclasses.replace(base, **sub)
        return dataclasses.replace(self, **changes)

    def override_value(self, name: str) -> object:
        """The value this scenario holds for the override field ``name`` (a name of
        :meth:`accepted_overrides`): ``s.with_overrides(**{name: s.override_value(name)})`` is ``s``."""
        check_keywords("scenario override", [name], self.accepted_overrides())
        top, groups = _override_names()
        if name in top:
            return getattr(self, name)
        for group, names in groups.items():  # the order with_overrides applies them in
            if name in names:
                return getattr(getattr(self, group), names[name])
        raise AssertionError(name)  # accepted_overrides lists only the names above

    @staticmethod
    def accepted_overrides() -> list[str]:
        top, groups = _override_names()
        return sorted(set(top).union(*groups.values()))


def _override_names() -> tuple[set[str], dict[str, dict[str, str]]]:
    """The override keywords of a Scenario: its own fields (less ``name``), and per nested settings
    group (plant, mismatch, disturbance, noise) each keyword with the group field it sets."""
    top = {f.name for f in dataclasses.fields(Scenario)} - {"name"}
    groups = {
        "plant": {f.name: f.name for f in dataclasses.fields(PlantParams)},
        "mismatch": {f"mismatch_{f.name}": f.name for f in dataclasses.fields(Mismatch)},
        "disturbance": {f.name: f.name for f in dataclasses.fields(Disturbance)},
        "noise": {f.name: f.name for f in dataclasses.fields(SensorNoise)},
    }
    return top, groups


def sine_bounds(f1: tuple[float, float, float], f2: tuple[float, float, float],
                f2_cosine: bool = True) -> OutputBounds:
    """Bounds F1 = c + a sin(w t), F2 = c + a cos(w t) (the paper's form) from (c, a, w) triples."""
    return OutputBounds(SineBound(*f1), SineBound(*f2, phase=math.pi / 2 if f2_cosine else 0.0))
