"""The controller coordinates x3 = A (P1 - P2) / m (eq. 6) against the pressure form of the plant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydro_env.disturbance import Disturbance
from hydro_env.dynamics import N_STATE, plant_rhs
from hydro_env.normal_form import chamber_volumes, g3_of, th2_of, th3_of, x3_of, xi3_of
from hydro_env.params import PlantParams
from tests.reference_model import roots_by_hand

PARAMS = [PlantParams(), PlantParams(area=5e-4, mass=120.0, bulk_modulus=8e8, damping=300.0, leakage=3e-11,
                                     flow_gain=2e-8, v01=3e-3, v02=1.5e-3, supply_pressure=2.1e7,
                                     return_pressure=4e5, stroke=2.5)]


def _states(pp: PlantParams, rng: np.random.Generator, n: int):
    for _ in range(n):
        yield (rng.uniform(-0.95, 0.95) * pp.stroke, rng.uniform(-3, 3),
               rng.uniform(pp.return_pressure, pp.supply_pressure),
               rng.uniform(pp.return_pressure, pp.supply_pressure), rng.uniform(-20, 20))


@pytest.mark.parametrize("pp", PARAMS)
@pytest.mark.parametrize("flow_amp", [0.0, 2e-6])
def test_x3_dynamics_match_pressure_form(pp, flow_amp):
    """A (dP1 - dP2) / m = g3 u - xi3 - th3 x3 + phi3, phi3 = (A be / m)(q1/V1 + q2/V2).

    Constant parameters, no friction, no force disturbance; the flow disturbance is added by hand.
    """
    dist = Disturbance(flow_amp=flow_amp, flow_omega=math.pi)
    p, d = pp.to_array(), dist.to_array()
    rng = np.random.default_rng(3)
    dx, dbuf = np.zeros(N_STATE), np.zeros(N_STATE)
    for y, v, p1, p2, u in _states(pp, rng, 300):
        t = rng.uniform(0, 10)
        plant_rhs(t, np.array([y, v, p1, p2, u]), u, p, d, dbuf, dx)
        lhs = pp.area * (dx[2] - dx[3]) / pp.mass
        x3 = x3_of(p1, p2, p)
        g3 = g3_of(u, y, p1, p2, p, 0.0)
        xi3, th3 = xi3_of(y, v, p), th3_of(y, p)
        vol1, vol2 = pp.v01 + pp.area * y, pp.v02 - pp.area * y
        q1, q2 = flow_amp * math.sin(math.pi * t), flow_amp * math.cos(math.pi * t)
        phi3 = pp.area * pp.bulk_modulus / pp.mass * (q1 / vol1 + q2 / vol2)
        terms = (g3 * u, xi3, th3 * x3, phi3)
        rhs = terms[0] - terms[1] - terms[2] + terms[3]
        assert abs(lhs - rhs) <= 1e-9 * sum(abs(s) for s in terms), (y, v, p1, p2, u)
        # and the mechanical row: dx2/dt = x3 - th2 x2 (phi2 = 0 here)
        assert dx[1] == pytest.approx(x3 - th2_of(p) * v, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("pp", PARAMS)
def test_normal_form_coefficients_by_hand(pp):
    p = pp.to_array()
    a, m, be, ku, ct = pp.area, pp.mass, pp.bulk_modulus, pp.flow_gain, pp.leakage
    rng = np.random.default_rng(4)
    for y, v, p1, p2, u in _states(pp, rng, 50):
        vol1, vol2 = pp.v01 + a * y, pp.v02 - a * y
        assert chamber_volumes(y, p) == pytest.approx((vol1, vol2), rel=1e-14)
        r1, r2 = roots_by_hand(u, p1, p2, pp.supply_pressure, pp.return_pressure)
        assert g3_of(u, y, p1, p2, p, 0.0) == pytest.approx(a * be * ku / m * (r1 / vol1 + r2 / vol2),
                                                           rel=1e-12)
        assert g3_of(u, y, p1, p2, p, 0.0) >= 0.0
        assert xi3_of(y, v, p) == pytest.approx(a * a * be / m * (1 / vol1 + 1 / vol2) * v, rel=1e-12)
        assert th3_of(y, p) == pytest.approx(be * ct * (1 / vol1 + 1 / vol2), rel=1e-12)
        assert x3_of(p1, p2, p) == pytest.approx(a * (p1 - p2) / m, rel=1e-12, abs=1e-12)
    assert th2_of(p) == pytest.approx(pp.damping / pp.mass, rel=1e-15)


def test_g3_floor_at_zero_drop():
    """At a saturated chamber the orifice root is 0; the min_drop floor keeps g3 away from 0."""
    pp = PlantParams()
    p = pp.to_array()
    assert g3_of(1.0, 0.0, 7e6, 0.0, p, 0.0) == 0.0
    floored = g3_of(1.0, 0.0, 7e6, 0.0, p, 1e4)
    vol = pp.v01
    assert floored == pytest.approx(pp.area * pp.bulk_modulus * pp.flow_gain / pp.mass * 2 * 100.0 / vol,
                                    rel=1e-12)
    # the floor does not change g3 where the drops are larger than it
    assert g3_of(-1.0, 0.2, 3e6, 4e6, p, 1e4) == g3_of(-1.0, 0.2, 3e6, 4e6, p, 0.0)
