"""The named scenario families: the operating envelope around Example 3 and the mismatch scenario.

- ``example3-random``: Example 3 with random starts (y0, v0), references (sine of random amplitude,
  frequency and phase; multi-sine; point-to-point moves; smooth random) and noise levels.
- ``mismatch-random``: the same around ``mismatch``, plus ranges of the plant mismatch factors,
  Coulomb/Stribeck/viscous friction, servo-valve lag and the force and flow disturbances.
- ``example3-ood`` and ``mismatch-ood``: wider ranges, out of the two families' distribution:
  starts farther from the reference, faster and larger references, larger mismatch, a slower valve.

- ``example3-broad`` and ``mismatch-broad``: a broader training family (issue 33, not a test): each
  range spans the training family's and reaches halfway to the ood family's (geometrically for the
  log-uniform ones), so the ood families still hold conditions outside it.
- ``envelope-random``, ``envelope-ood`` and ``envelope-broad`` (:data:`MIXTURES`): the pairs mixed, as
  the envelope suites mix them.

Every range stays inside what the scenarios accept (checked when a family is built) and keeps every
reference inside Example 3's bounds (|yd| <= 0.05 m against F1, F2 >= 0.2 m).
"""

from __future__ import annotations

import math

import numpy as np

from hydro_env.family import (
    Choice,
    FamilyMixture,
    LogUniform,
    ReferenceFamily,
    ScenarioFamily,
    Uniform,
    scenario_from_draw,
)
from hydro_env.scenario import Scenario
from hydro_env.validation import check_choice

PI = math.pi


def _references(amp: float, w_low: float, w_high: float, move_low: float, knot_low: float
                ) -> tuple[ReferenceFamily, ...]:
    """The four kinds with amplitudes up to ``amp`` [m] and rates from w_low to w_high [rad/s]."""
    return (
        ReferenceFamily("sine", (("amplitude", Uniform(0.005, amp)), ("omega", LogUniform(w_low, w_high)),
                                 ("phase", Uniform(-PI, PI)))),
        ReferenceFamily("multisine", (("peak", Uniform(0.005, amp)), ("omega_low", Uniform(w_low, 0.8 * PI)),
                                      ("omega_high", Uniform(PI, w_high)),
                                      ("n_components", Choice((2, 3, 4, 5))))),
        ReferenceFamily("point_to_point", (("amplitude", Uniform(0.005, amp)), ("n_moves", 12),
                                           ("move_time", Uniform(move_low, 1.5)),
                                           ("dwell_time", Uniform(0.2, 1.0)))),
        ReferenceFamily("wiener", (("sigma", Uniform(0.005, amp)), ("limit", Uniform(0.005, amp)),
                                   ("knot_interval", Uniform(knot_low, 1.0)), ("horizon", 10.0))),
    )


NOISE = (("sigma_y", LogUniform(1e-5, 4e-5)), ("sigma_v", LogUniform(1e-4, 4e-4)),
         ("sigma_p1", LogUniform(1e3, 4e3)), ("sigma_p2", LogUniform(1e3, 4e3)))
START = (("y0", Uniform(-0.1, 0.1)), ("v0", Uniform(-0.05, 0.05)))
START_OOD = (("y0", Uniform(-0.2, 0.2)), ("v0", Uniform(-0.1, 0.1)))
REFS = _references(0.02, 0.5 * PI, 1.5 * PI, 0.5, 0.3)
REFS_OOD = _references(0.05, 0.3 * PI, 3.0 * PI, 0.25, 0.15)
# the broad training family's: each range spans the training family's and reaches halfway to the ood
# family's (geometric halfway for the log-uniform valve bandwidth); the Stribeck peak's is the halfway
# range alone (110-155 N), since it may not fall below the Coulomb force (up to 110 N here)
START_BROAD = (("y0", Uniform(-0.15, 0.15)), ("v0", Uniform(-0.075, 0.075)))
REFS_BROAD = _references(0.035, 0.4 * PI, 2.25 * PI, 0.375, 0.225)

# the plant's fields in the order a draw consumes them; the valve bandwidth and the disturbances'
# frequencies are log-uniform, the rest uniform
PLANT_FIELDS = ("mismatch_flow_gain", "mismatch_bulk_modulus", "mismatch_mass", "mismatch_leakage",
                "mismatch_damping", "coulomb_force", "stribeck_force", "viscous_friction",
                "valve_bandwidth_hz", "force_amp", "force_omega", "flow_amp", "flow_omega")
LOG_UNIFORM = ("valve_bandwidth_hz", "force_omega", "flow_omega")


def _plant(*ranges: tuple[float, float]) -> tuple[tuple[str, Uniform | LogUniform], ...]:
    """The plant overrides of a family: one (low, high) range per field of PLANT_FIELDS, in order."""
    if len(ranges) != len(PLANT_FIELDS):
        raise ValueError(f"{len(ranges)} plant ranges given, {len(PLANT_FIELDS)} needed ({PLANT_FIELDS})")
    return tuple((f, (LogUniform if f in LOG_UNIFORM else Uniform)(lo, hi))
                 for f, (lo, hi) in zip(PLANT_FIELDS, ranges))


PLANT = _plant((0.8, 1.0), (0.7, 1.0), (0.9, 1.2), (1.0, 2.0), (1.0, 1.5), (20.0, 70.0), (70.0, 110.0),
               (20.0, 60.0), (80.0, 400.0), (0.0, 40.0), (0.5 * PI, 2.0 * PI), (0.0, 4e-6),
               (0.5 * PI, 2.0 * PI))
PLANT_OOD = _plant((0.6, 1.1), (0.5, 1.2), (0.8, 1.5), (1.0, 3.0), (0.8, 2.0), (0.0, 150.0), (150.0, 200.0),
                   (0.0, 100.0), (20.0, 80.0), (0.0, 80.0), (0.3 * PI, 4.0 * PI), (0.0, 8e-6),
                   (0.3 * PI, 4.0 * PI))
PLANT_BROAD = _plant((0.7, 1.05), (0.6, 1.1), (0.85, 1.35), (1.0, 2.5), (0.9, 1.75), (10.0, 110.0),
                     (110.0, 155.0), (10.0, 80.0), (40.0, 400.0), (0.0, 60.0), (0.4 * PI, 3.0 * PI),
                     (0.0, 6e-6), (0.4 * PI, 3.0 * PI))

def _pair(kind: str, start: tuple, refs: tuple, plant: tuple, example3_text: str, mismatch_text: str
          ) -> dict[str, ScenarioFamily]:
    """``example3-<kind>`` (the nominal plant) and ``mismatch-<kind>`` (the same ranges, plus the plant's)."""
    return {f"example3-{kind}": ScenarioFamily(f"example3-{kind}", "example3", start + NOISE, refs,
                                               example3_text),
            f"mismatch-{kind}": ScenarioFamily(f"mismatch-{kind}", "mismatch", start + NOISE + plant, refs,
                                               mismatch_text)}


FAMILIES: dict[str, ScenarioFamily] = {
    **_pair("random", START, REFS, PLANT,
            "Example 3 with random starts, references (sine, multi-sine, point-to-point, smooth random) "
            "and noise levels.",
            "mismatch with random starts, references, noise, plant mismatch, friction, valve lag and "
            "disturbances."),
    **_pair("ood", START_OOD, REFS_OOD, PLANT_OOD,
            "example3-random with farther starts and faster, larger references.",
            "mismatch-random with farther starts, faster references, larger mismatch and friction and a "
            "slower valve (20-80 Hz)."),
    **_pair("broad", START_BROAD, REFS_BROAD, PLANT_BROAD,
            "example3-random with each start and reference range halfway to example3-ood's: a broader "
            "training family (issue 33), not a test.",
            "mismatch-random with each range halfway to mismatch-ood's (valve 40-400 Hz): a broader "
            "training family (issue 33), not a test."),
}


# the suites' training distributions: envelope-v0 holds example3-random and mismatch-random conditions
# in equal numbers, envelope-ood-v0 the two ood families
MIXTURES: dict[str, FamilyMixture] = {
    "envelope-random": FamilyMixture(
        "envelope-random", (FAMILIES["example3-random"], FAMILIES["mismatch-random"]),
        "example3-random or mismatch-random, one of the two at each draw: what envelope-v0 samples."),
    "envelope-ood": FamilyMixture(
        "envelope-ood", (FAMILIES["example3-ood"], FAMILIES["mismatch-ood"]),
        "example3-ood or mismatch-ood, one of the two at each draw: what envelope-ood-v0 samples."),
    "envelope-broad": FamilyMixture(
        "envelope-broad", (FAMILIES["example3-broad"], FAMILIES["mismatch-broad"]),
        "example3-broad or mismatch-broad, one of the two at each draw: a broader training family "
        "(issue 33), halfway between envelope-random and envelope-ood."),
}
FAMILY_NAMES = (*FAMILIES, *MIXTURES)


def get_family(name: str) -> ScenarioFamily | FamilyMixture:
    """The family or mixture called ``name``; unknown names raise, listing the accepted ones."""
    check_choice("family", name, FAMILY_NAMES)
    return FAMILIES[name] if name in FAMILIES else MIXTURES[name]


def draw_scenario(family: str, seed: int) -> Scenario:
    """The scenario that ``family``'s draw seeded ``seed`` gives (the same seed, the same scenario):
    how the held-out draws of agents.selection and the studies' fresh draws are made."""
    return scenario_from_draw(get_family(family).draw(np.random.default_rng(seed)))
