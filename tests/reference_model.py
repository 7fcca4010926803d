"""An independent, plain-Python restatement of the plant (paper eqs. 1-8) for the tests.

Written from /work/shared/spec/paper-reading.md, not from hydro_env/dynamics.py: it takes named
PlantParams / Disturbance fields (no index constants), writes the orifice roots out case by case and
evaluates the disturbance profiles documented in hydro_env/disturbance.py from their formulas.
"""

from __future__ import annotations

import math

from hydro_env.disturbance import Disturbance
from hydro_env.params import PlantParams


def roots_by_hand(u: float, p1: float, p2: float, ps: float, pr: float) -> tuple[float, float]:
    """Eq. 5 with the pressure drop clamped at zero: u >= 0 opens P->A, B->T; u < 0 opens A->T, P->B."""
    if u >= 0.0:
        d1, d2 = ps - p1, p2 - pr
    else:
        d1, d2 = p1 - pr, ps - p2
    return math.sqrt(d1) if d1 > 0.0 else 0.0, math.sqrt(d2) if d2 > 0.0 else 0.0


def disturbance_by_hand(d: Disturbance, t: float) -> tuple[float, float, float, float, float]:
    """(B(t)/B, be(t)/be, d1 [N], q1, q2 [m^3/s]) from the profiles in hydro_env/disturbance.py."""
    return (1.0 + d.damping_rel * math.sin(d.damping_omega * t),
            1.0 + d.bulk_rel * math.sin(d.bulk_omega * t),
            d.force_amp * math.sin(d.force_omega * t),
            d.flow_amp * math.sin(d.flow_omega * t),
            d.flow_amp * math.cos(d.flow_omega * t))


def friction_by_hand(pp: PlantParams, v: float) -> float:
    """Viscous + tanh-smoothed Coulomb/Stribeck friction, as documented in PlantParams."""
    level = pp.coulomb_force
    if pp.stribeck_force > 0.0:
        level = pp.coulomb_force + (pp.stribeck_force - pp.coulomb_force) * math.exp(
            -((v / pp.stribeck_velocity) ** 2))
    smooth = math.tanh(v / pp.friction_velocity) if (pp.coulomb_force or pp.stribeck_force) else 0.0
    return pp.viscous_friction * v + level * smooth


def rhs_by_hand(pp: PlantParams, d: Disturbance, t: float, state, u_cmd: float) -> list[float]:
    """d/dt [y, v, P1, P2, uv] for pressures inside [Pr, Ps]."""
    y, v, p1, p2, uv = state
    lag = pp.valve_bandwidth_hz > 0.0
    u = uv if lag else u_cmd
    b_rel, be_rel, d1, q1, q2 = disturbance_by_hand(d, t)
    r1, r2 = roots_by_hand(u, p1, p2, pp.supply_pressure, pp.return_pressure)
    big_q1 = pp.flow_gain * u * r1
    big_q2 = pp.flow_gain * u * r2
    vol1 = pp.v01 + pp.area * y
    vol2 = pp.v02 - pp.area * y
    be = pp.bulk_modulus * be_rel
    load = p1 - p2
    acc = (pp.area * load - pp.damping * b_rel * v - friction_by_hand(pp, v) + d1) / pp.mass
    dp1 = be / vol1 * (-pp.area * v - pp.leakage * load + big_q1 + q1)
    dp2 = be / vol2 * (pp.area * v + pp.leakage * load - big_q2 - q2)
    duv = 2.0 * math.pi * pp.valve_bandwidth_hz * (u_cmd - uv) if lag else 0.0
    return [v, acc, dp1, dp2, duv]
