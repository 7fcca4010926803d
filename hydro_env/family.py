"""Scenario families: a base scenario plus distributions over its override fields and its reference.

``family.sample(rng)`` returns a validated :class:`Scenario`; ``family.draw(rng)`` the JSON-ready
record of what was drawn, which :func:`scenario_from_draw` turns back into the same scenario (the
frozen suites store draws). Draws consume the generator in a fixed order (the overrides in their
declared order, then the reference's kind and parameters), so one seed gives one draw.

Distributions: :class:`Uniform`, :class:`LogUniform` (uniform in log), :class:`Choice` (uniform over
options). A field may also be a plain constant. References: a :class:`ReferenceFamily` per kind,
chosen uniformly; their random parts (multi-sine phases, move targets, the Wiener path) take a seed
drawn from the same generator.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hydro_env.multisine import MultiSineReference
from hydro_env.point_to_point import PointToPointReference
from hydro_env.random_reference import WienerReference
from hydro_env.reference import Reference, SineReference, reference_from_dict, reference_to_dict
from hydro_env.scenario import Scenario
from hydro_env.scenarios import SCENARIOS, make_scenario
from hydro_env.validation import check_choice, check_keywords

SEED_HIGH = 2**31  # reference seeds are drawn in [0, SEED_HIGH)


@dataclass(frozen=True)
class Uniform:
    """Uniform on [low, high]."""

    low: float
    high: float

    def validate(self, name: str) -> None:
        lo, hi = float(self.low), float(self.high)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise ValueError(f"{name}: Uniform(low={self.low!r}, high={self.high!r}) is not a range; "
                             "allowed: finite low <= high")

    def sample(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.low, self.high))

    def extremes(self) -> tuple[Any, ...]:
        return (float(self.low), float(self.high))

    def narrowed(self, width: float, center: float | None = None) -> Uniform:
        """The range shrunk about ``center`` (default: the midpoint; clipped into the range) to
        ``width`` of its extent on each side: 1 gives the range, 0 the point ``center``."""
        w = check_width(width)
        if w == 1.0:
            return self
        lo, hi = float(self.low), float(self.high)
        c = 0.5 * (lo + hi) if center is None else min(max(float(center), lo), hi)
        return Uniform(max(lo, c - w * (c - lo)), min(hi, c + w * (hi - c)))  # no rounding outside


@dataclass(frozen=True)
class LogUniform:
    """exp(Uniform(log low, log high)), for positive scale-like fields (frequencies, noise levels)."""

    low: float
    high: float

    def validate(self, name: str) -> None:
        lo, hi = float(self.low), float(self.high)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
            raise ValueError(f"{name}: LogUniform(low={self.low!r}, high={self.high!r}) is not a range; "
                             "allowed: finite 0 < low <= high")

    def sample(self, rng: np.random.Generator) -> float:
        return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))

    def extremes(self) -> tuple[Any, ...]:
        return (float(self.low), float(self.high))

    def narrowed(self, width: float, center: float | None = None) -> LogUniform:
        """As :meth:`Uniform.narrowed`, in log: about the geometric midpoint by default."""
        w = check_width(width)
        if w == 1.0:
            return self
        lo, hi = math.log(self.low), math.log(self.high)
        c = 0.5 * (lo + hi) if center is None or center <= 0 else min(max(math.log(center), lo), hi)
        return LogUniform(max(float(self.low), math.exp(c - w * (c - lo))),
                          min(float(self.high), math.exp(c + w * (hi - c))))


@dataclass(frozen=True)
class Choice:
    """One of ``options``, uniformly."""

    options: tuple[Any, ...]

    def validate(self, name: str) -> None:
        if not isinstance(self.options, tuple) or len(self.options) == 0:
            raise ValueError(f"{name}: Choice(options={self.options!r}) needs a non-empty tuple of options")

    def sample(self, rng: np.random.Generator) -> Any:
        v = self.options[int(rng.integers(len(self.options)))]
        return v.item() if isinstance(v, np.generic) else v

    def extremes(self) -> tuple[Any, ...]:
        return self.options

    def narrowed(self, width: float, center: Any = None) -> Choice:
        """Unchanged: a choice among discrete options has no width (a curriculum narrows ranges)."""
        return self


Distribution = Uniform | LogUniform | Choice
DISTRIBUTIONS = (Uniform, LogUniform, Choice)


def _sample(value: Any, rng: np.random.Generator) -> Any:
    return value.sample(rng) if isinstance(value, DISTRIBUTIONS) else value


def _extremes(value: Any) -> tuple[Any, ...]:
    return value.extremes() if isinstance(value, DISTRIBUTIONS) else (value,)


def check_width(width: Any, name: str = "width") -> float:
    """``float(width)`` if it is a real number in [0, 1], else a ValueError naming it as ``name``."""
    if isinstance(width, bool) or not isinstance(width, int | float) or not 0.0 <= float(width) <= 1.0:
        raise ValueError(f"{name} = {width!r} is outside the allowed range [0, 1] (1: the family as "
                         "defined, 0: every range at its center)")
    return float(width)


def _narrowed(value: Any, width: float, center: Any = None) -> Any:
    if isinstance(value, DISTRIBUTIONS):
        numeric = isinstance(center, int | float) and not isinstance(center, bool)
        return value.narrowed(width, center if numeric else None)
    return value


def _sine(amplitude: float = 0.01, omega: float = math.pi, phase: float = 0.0,
          rise_time: float = 1.0) -> SineReference:
    return SineReference(amplitude, omega, phase, rise_time)


def _multisine(peak: float = 0.01, omega_low: float = 0.5 * math.pi, omega_high: float = 2.0 * math.pi,
               n_components: int = 4, rise_time: float = 1.0, seed: int = 0) -> MultiSineReference:
    return MultiSineReference.random_phases(peak, omega_low, omega_high, int(n_components), seed, rise_time)


def _point_to_point(amplitude: float = 0.01, n_moves: int = 6, move_time: float = 1.0,
                    dwell_time: float = 0.5, seed: int = 0) -> PointToPointReference:
    return PointToPointReference.random_moves(amplitude, int(n_moves), seed, move_time, dwell_time)


def _wiener(sigma: float = 0.01, limit: float = 0.02, knot_interval: float = 0.5, horizon: float = 10.0,
            seed: int = 0) -> WienerReference:
    return WienerReference(sigma, limit, knot_interval, horizon, seed)


# kind -> builder; a builder's keywords are the parameters a ReferenceFamily may distribute
REFERENCE_BUILDERS = {"sine": _sine, "multisine": _multisine, "point_to_point": _point_to_point,
                      "wiener": _wiener}


def _builder_params(kind: str) -> list[str]:
    return list(inspect.signature(REFERENCE_BUILDERS[kind]).parameters)


@dataclass(frozen=True)
class ReferenceFamily:
    """References of one ``kind`` (sine, multisine, point_to_point, wiener) with distributed
    parameters; a random kind's ``seed`` is drawn from the family's generator unless given."""

    kind: str
    params: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        check_choice("reference kind", self.kind, REFERENCE_BUILDERS)
        params = tuple(self.params.items()) if isinstance(self.params, Mapping) else tuple(self.params)
        object.__setattr__(self, "params", params)
        check_keywords(f"{self.kind} reference family", [k for k, _ in params], _builder_params(self.kind))
        for k, v in params:
            if isinstance(v, DISTRIBUTIONS):
                v.validate(f"reference[{self.kind}].{k}")
        # every extreme of every range builds a valid reference (the others at their first extreme)
        base = {k: _extremes(v)[0] for k, v in params}
        for k, v in params:
            for x in _extremes(v):
                try:
                    REFERENCE_BUILDERS[self.kind](**dict(base, **{k: x}))
                except (TypeError, ValueError) as err:
                    raise ValueError(f"reference[{self.kind}].{k} = {x!r} (range end of {v!r}) is refused: "
                                     f"{err}") from None

    def narrowed(self, width: float) -> ReferenceFamily:
        """Every range shrunk to ``width`` about its midpoint (see :meth:`Uniform.narrowed`)."""
        return ReferenceFamily(self.kind, tuple((k, _narrowed(v, width)) for k, v in self.params))

    def sample(self, rng: np.random.Generator) -> Reference:
        kw = {k: _sample(v, rng) for k, v in self.params}
        if "seed" in _builder_params(self.kind) and "seed" not in kw:
            kw["seed"] = int(rng.integers(SEED_HIGH))
        return REFERENCE_BUILDERS[self.kind](**kw)


@dataclass(frozen=True)
class ScenarioFamily:
    """A base scenario (a name of SCENARIOS) with distributions over override fields and references.

    ``overrides``: (field, distribution or constant) pairs, any name of
    ``Scenario.accepted_overrides()`` except ``reference``; ``references``: the reference families,
    one chosen uniformly per draw (empty: the base scenario's reference).
    """

    name: str
    base: str
    overrides: tuple[tuple[str, Any], ...] = ()
    references: tuple[ReferenceFamily, ...] = ()
    description: str = ""
    base_scenario: Scenario = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_choice(f"family {self.name!r} base", self.base, SCENARIOS)
        ov = tuple(self.overrides.items()) if isinstance(self.overrides, Mapping) else tuple(self.overrides)
        object.__setattr__(self, "overrides", ov)
        object.__setattr__(self, "references", tuple(self.references))
        accepted = [n for n in Scenario.accepted_overrides() if n != "reference"]
        check_keywords(f"family {self.name!r} override", [k for k, _ in ov], accepted)
        for r in self.references:
            if not isinstance(r, ReferenceFamily):
                raise TypeError(f"family {self.name!r}: references must be ReferenceFamily, got {r!r}")
        base = make_scenario(self.base)
        object.__setattr__(self, "base_scenario", base)
        # each range end must be a valid value of its field on the base scenario, the other fields
        # at their first extremes (so that coupled fields, e.g. stribeck >= coulomb, are judged together)
        for k, v in ov:
            if isinstance(v, DISTRIBUTIONS):
                v.validate(f"family {self.name!r} {k}")
        lows = {k: _extremes(v)[0] for k, v in ov}
        for k, v in ov:
            for x in _extremes(v):
                try:
                    base.with_overrides(**dict(lows, **{k: x}))
                except (TypeError, ValueError) as err:
                    raise ValueError(f"family {self.name!r}: {k} = {x!r} (range end of {v!r}) is refused "
                                     f"on scenario {self.base!r}: {err}") from None

    def narrowed(self, width: float) -> ScenarioFamily:
        """The family with every range shrunk to ``width`` (in [0, 1]) of its extent about the base
        scenario's value of the field (the midpoint where the base's value is not a number; clipped
        into the range), and every reference range about its midpoint; choices unchanged. Width 1
        is this family, with the same name, so that a curriculum's draws name the family they
        widen towards. Draws consume the generator in the same order at every width."""
        w = check_width(width)
        if w == 1.0:
            return self
        base = self.base_scenario
        ov = tuple((k, _narrowed(v, w, base.override_value(k))) for k, v in self.overrides)
        return ScenarioFamily(self.name, self.base, ov, tuple(r.narrowed(w) for r in self.references),
                              self.description)

    def draw(self, rng: np.random.Generator) -> dict[str, Any]:
        """What one scenario of the family is: {"family", "base", "overrides", "reference"}."""
        drawn = {k: _sample(v, rng) for k, v in self.overrides}
        ref = None
        if self.references:
            rf = self.references[int(rng.integers(len(self.references)))]
            ref = reference_to_dict(rf.sample(rng))
        return {"family": self.name, "base": self.base, "overrides": drawn, "reference": ref}

    def sample(self, rng: np.random.Generator) -> Scenario:
        """A validated scenario drawn with ``rng`` (see :meth:`draw`)."""
        return scenario_from_draw(self.draw(rng))


@dataclass(frozen=True)
class FamilyMixture:
    """Families drawn from in turn: each draw picks one member uniformly, then draws from it (the
    record's ``"family"`` names the member). ``base_scenario`` is the first member's: it gives the
    spaces an environment is built with before its first reset. The envelope suites mix their
    families in equal numbers; a mixture of the same members is their training distribution."""

    name: str
    members: tuple[ScenarioFamily, ...]
    description: str = ""

    def __post_init__(self) -> None:
        members = tuple(self.members)
        object.__setattr__(self, "members", members)
        if not members or not all(isinstance(m, ScenarioFamily) for m in members):
            raise ValueError(f"mixture {self.name!r}: members must be a non-empty tuple of ScenarioFamily, "
                             f"got {self.members!r}")

    @property
    def base_scenario(self) -> Scenario:
        return self.members[0].base_scenario

    def narrowed(self, width: float) -> FamilyMixture:
        """Each member narrowed (:meth:`ScenarioFamily.narrowed`)."""
        w = check_width(width)
        if w == 1.0:
            return self
        return FamilyMixture(self.name, tuple(m.narrowed(w) for m in self.members), self.description)

    def draw(self, rng: np.random.Generator) -> dict[str, Any]:
        """One member's :meth:`ScenarioFamily.draw`, the member chosen first from ``rng``."""
        return self.members[int(rng.integers(len(self.members)))].draw(rng)

    def sample(self, rng: np.random.Generator) -> Scenario:
        return scenario_from_draw(self.draw(rng))


def scenario_from_draw(draw: Mapping[str, Any]) -> Scenario:
    """The scenario of a record of :meth:`ScenarioFamily.draw` (or of a suite's condition)."""
    kw: dict[str, Any] = dict(draw["overrides"])
    if draw.get("reference") is not None:
        kw["reference"] = reference_from_dict(draw["reference"])
    sc = make_scenario(draw["base"], **kw)
    return dataclasses.replace(sc, name=str(draw.get("family", sc.name)))
