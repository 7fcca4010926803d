"""The named scenarios: the paper's Examples 1-3 and mismatch scenarios beyond it.

Choices the paper leaves open (each listed in the README with its reason):
- Disturbances (not given in the paper): B(t) = B (1 + 0.2 sin(0.5 pi t)), be(t) = be (1 + 0.1 sin(t)),
  d1 = 20 sin(pi t) N, q1 = 2e-6 sin(pi t), q2 = 2e-6 cos(pi t) m^3/s. Bounded and smooth
  (Assumption 2), of the size used in this group's papers.
- Example 1 starts at x1(0) = 0 m (feasible); the paper's x1(0) = 1 m is ``example1_paper_start``.
- Example 1 and 2 are unsaturated in the paper: u_max = 1000 V there, far above what C1 asks.
- Example 3's noise (not given): sigma_y = 2e-5 m, sigma_v = 2e-4 m/s, sigma_P = 2e3 Pa; x1(0) = 0.
- The mismatch scenarios add unmodelled Coulomb/Stribeck friction and parameter errors to Example 3.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

from hydro_env.disturbance import Disturbance
from hydro_env.noise import SensorNoise
from hydro_env.params import Mismatch, PlantParams
from hydro_env.reference import SineReference
from hydro_env.scenario import Scenario, sine_bounds
from hydro_env.validation import check_choice

PI = math.pi

PAPER_DISTURBANCE = Disturbance(damping_rel=0.2, damping_omega=0.5 * PI, bulk_rel=0.1, bulk_omega=1.0,
                                force_amp=20.0, force_omega=PI, flow_amp=2e-6, flow_omega=PI)
EXAMPLE3_NOISE = SensorNoise(sigma_y=2e-5, sigma_v=2e-4, sigma_p1=2e3, sigma_p2=2e3)


def example1(**kw: object) -> Scenario:
    return Scenario(
        name="example1",
        reference=SineReference(0.5, PI),
        bounds=sine_bounds((1.0, 0.2, 0.5 * PI), (0.9, 0.2, PI)),
        disturbance=PAPER_DISTURBANCE, y0=0.0, duration=10.0, u_max=1000.0,
        control_period=1e-4, substep=1e-4, error_scale=1e-3, steady_window=(4.0, 10.0),
        description="Paper Example 1: C1-C5 and C2, no noise, no saturation, x1(0) = 0 m.",
    ).with_overrides(**kw)


def example1_paper_start(**kw: object) -> Scenario:
    return dataclasses.replace(
        example1(y0=1.0), name="example1_paper_start",
        description="Example 1 from the paper's x1(0) = 1 m, 0.1 m below F2(0).").with_overrides(**kw)


def example2(**kw: object) -> Scenario:
    return Scenario(
        name="example2",
        reference=SineReference(0.2, 0.5 * PI),
        bounds=sine_bounds((0.7, 0.2, 0.5 * PI), (0.6, 0.2, PI)),
        disturbance=PAPER_DISTURBANCE, y0=0.1, duration=6.0, u_max=1000.0,
        control_period=1e-4, substep=1e-4, error_scale=1e-3, steady_window=(2.0, 6.0),
        description="Paper Example 2: convergence by tP = 1 s from several x1(0) (default 0.1 m).",
    ).with_overrides(**kw)


def example3(**kw: object) -> Scenario:
    return Scenario(
        name="example3",
        reference=SineReference(0.01, PI),
        bounds=sine_bounds((0.3, 0.1, 0.5 * PI), (0.4, 0.1, PI)),
        disturbance=PAPER_DISTURBANCE, noise=EXAMPLE3_NOISE, y0=0.0, duration=10.0, u_max=10.0,
        error_scale=1e-4, steady_window=(2.0, 10.0),
        description="Paper Example 3: measurement noise and +-10 V saturation, C1 against PID.",
    ).with_overrides(**kw)


def mismatch(**kw: object) -> Scenario:
    return Scenario(
        name="mismatch",
        reference=SineReference(0.01, PI),
        bounds=sine_bounds((0.3, 0.1, 0.5 * PI), (0.4, 0.1, PI)),
        plant=PlantParams(coulomb_force=50.0, stribeck_force=70.0, stribeck_velocity=0.005,
                          viscous_friction=40.0),
        mismatch=Mismatch(flow_gain=0.9, bulk_modulus=0.8, mass=1.1, leakage=1.5, damping=1.25),
        disturbance=PAPER_DISTURBANCE, noise=EXAMPLE3_NOISE, y0=0.0, duration=10.0, u_max=10.0,
        error_scale=1e-4, steady_window=(2.0, 10.0),
        description="Example 3 with unmodelled Coulomb/Stribeck friction and parameter errors "
                    "(ku -10 %, be -20 %, m +10 %, Ct +50 %, B +25 %) that C1 is not told about.",
    ).with_overrides(**kw)


def mismatch_valve(**kw: object) -> Scenario:
    sc = mismatch(valve_bandwidth_hz=100.0, quant_y=1e-6)
    return dataclasses.replace(
        sc, name="mismatch_valve",
        description=sc.description + " Plus a 100 Hz servo-valve lag and 1 um position quantisation.",
    ).with_overrides(**kw)


SCENARIOS: dict[str, Callable[..., Scenario]] = {
    "example1": example1,
    "example1_paper_start": example1_paper_start,
    "example2": example2,
    "example3": example3,
    "mismatch": mismatch,
    "mismatch_valve": mismatch_valve,
}


def make_scenario(name: str | Scenario, **overrides: object) -> Scenario:
    """The scenario called ``name`` with keyword overrides; unknown names list the accepted ones."""
    if isinstance(name, Scenario):
        return name.with_overrides(**overrides)
    check_choice("scenario", name, SCENARIOS)
    return SCENARIOS[name](**overrides)
