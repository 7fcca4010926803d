"""The pressure-form plant (eqs. 1-8): orifice roots, right-hand side, pressure range and end stops."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydro_env.core import new_work
from hydro_env.disturbance import Disturbance
from hydro_env.dynamics import (
    N_STATE,
    STATUS_NUMERICAL,
    STATUS_OK,
    advance_period,
    friction_force,
    orifice_roots,
    plant_rhs,
    project_state,
    rk4_period,
)
from hydro_env.params import PlantParams
from hydro_env.scenarios import PAPER_DISTURBANCE
from tests.reference_model import friction_by_hand, rhs_by_hand, roots_by_hand

PS, PR = 7e6, 5e5


@pytest.mark.parametrize("u,p1,p2,expected", [
    # u >= 0: R1 = sqrt(Ps - P1), R2 = sqrt(P2 - Pr)  (numbers worked out by hand)
    (2.0, 3e6, 5e6, (2000.0, math.sqrt(4.5e6))),
    (0.0, 6.99e6, 5.1e5, (100.0, 100.0)),
    # u < 0: R1 = sqrt(P1 - Pr), R2 = sqrt(Ps - P2)
    (-2.0, 3e6, 5e6, (math.sqrt(2.5e6), math.sqrt(2e6))),
    (-1e-9, 5.1e5, 6.96e6, (100.0, 200.0)),
])
def test_orifice_roots_by_hand(u, p1, p2, expected):
    r1, r2 = orifice_roots(u, p1, p2, PS, PR)
    assert r1 == pytest.approx(expected[0], rel=1e-12)
    assert r2 == pytest.approx(expected[1], rel=1e-12)


@pytest.mark.parametrize("u,p1,p2", [
    (1.0, 7.5e6, 4e5),   # P1 > Ps and P2 < Pr: both drops negative for u > 0
    (-1.0, 4e5, 7.5e6),  # P1 < Pr and P2 > Ps: both drops negative for u < 0
    (1.0, PS, PR), (-1.0, PR, PS),
])
def test_negative_pressure_drop_is_clamped(u, p1, p2):
    r1, r2 = orifice_roots(u, p1, p2, PS, PR)
    assert (r1, r2) == (0.0, 0.0)


def test_orifice_roots_random_against_hand():
    rng = np.random.default_rng(1)
    for _ in range(200):
        u = rng.uniform(-10, 10)
        p1, p2 = rng.uniform(PR - 1e6, PS + 1e6, 2)
        got = orifice_roots(u, p1, p2, PS, PR)
        want = roots_by_hand(u, p1, p2, PS, PR)
        assert got == pytest.approx(want, rel=1e-13, abs=0.0)
        assert all(math.isfinite(r) and r >= 0.0 for r in got)


def test_friction_by_hand():
    pp = PlantParams(coulomb_force=50.0, stribeck_force=70.0, stribeck_velocity=0.005, viscous_friction=40.0,
                     friction_velocity=1e-3)
    p = pp.to_array()
    for v in (-0.1, -0.004, -1e-4, 0.0, 2e-4, 0.005, 0.3):
        assert friction_force(v, p) == pytest.approx(friction_by_hand(pp, v), rel=1e-13, abs=1e-13)
    # far from zero speed: viscous + Coulomb with the sign of v; breakaway near 0 exceeds Coulomb
    assert friction_force(1.0, p) == pytest.approx(40.0 + 50.0, rel=1e-12)
    assert friction_force(-1.0, p) == pytest.approx(-90.0, rel=1e-12)
    assert friction_force(0.003, p) > 50.0 + 40.0 * 0.003 + 5.0
    assert friction_force(0.3, PlantParams().to_array()) == 0.0


@pytest.mark.parametrize("fidelity", [{}, {"valve_bandwidth_hz": 100.0, "coulomb_force": 30.0,
                                           "stribeck_force": 45.0, "viscous_friction": 10.0}])
def test_rhs_against_hand_computation(fidelity):
    pp = PlantParams(return_pressure=3e5, **fidelity)
    p = pp.to_array()
    dist = PAPER_DISTURBANCE
    rng = np.random.default_rng(2)
    dx = np.zeros(N_STATE)
    dbuf = np.zeros(N_STATE)
    for _ in range(100):
        t = rng.uniform(0, 10)
        x = np.array([rng.uniform(-1.4, 1.4), rng.uniform(-2, 2), rng.uniform(3e5, 7e6),
                      rng.uniform(3e5, 7e6), rng.uniform(-10, 10)])
        u_cmd = rng.uniform(-10, 10)
        plant_rhs(t, x, u_cmd, p, dist.to_array(), dbuf, dx)
        want = rhs_by_hand(pp, dist, t, x, u_cmd)
        np.testing.assert_allclose(dx, want, rtol=1e-11, atol=1e-12)


def test_rhs_uses_clamped_pressures():
    """A state with P1 above Ps (mid RK4 stage) gives the derivative of the clamped state, finite."""
    pp = PlantParams()
    p, d = pp.to_array(), Disturbance().to_array()
    dx_out, dx_edge, dbuf = np.zeros(N_STATE), np.zeros(N_STATE), np.zeros(N_STATE)
    plant_rhs(0.0, np.array([0.1, 0.2, 7.3e6, -2e5, 0.0]), 5.0, p, d, dbuf, dx_out)
    plant_rhs(0.0, np.array([0.1, 0.2, 7e6, 0.0, 0.0]), 5.0, p, d, dbuf, dx_edge)
    assert np.all(np.isfinite(dx_out))
    np.testing.assert_array_equal(dx_out, dx_edge)
    # with both orifices shut (zero drops) only piston motion and leakage act on the chambers
    a, be, v1 = pp.area, pp.bulk_modulus, pp.v01 + pp.area * 0.1
    assert dx_edge[2] == pytest.approx(be / v1 * (-a * 0.2 - pp.leakage * 7e6), rel=1e-12)


@pytest.mark.parametrize("u_cmd", [1000.0, -1000.0, 10.0, -10.0, 0.0])
@pytest.mark.parametrize("v0", [8.0, -8.0, 0.0])
@pytest.mark.parametrize("pr", [0.0, 1e6])
def test_pressures_stay_in_range_under_extreme_commands(u_cmd, v0, pr):
    pp = PlantParams(return_pressure=pr)
    p, dist = pp.to_array(), PAPER_DISTURBANCE.to_array()
    work = new_work()
    x = np.array([0.0, v0, 0.5 * (7e6 + pr), 0.5 * (7e6 + pr), 0.0])
    lo_seen, hi_seen = math.inf, -math.inf
    for k in range(300):  # 0.3 s at 1 ms periods: long enough to reach an end stop at 1000 V
        status = advance_period(k * 1e-3, x, u_cmd, 10, 1e-4, p, dist, work)
        assert status == STATUS_OK
        assert np.all(np.isfinite(x))
        assert pr <= x[2] <= 7e6 and pr <= x[3] <= 7e6
        assert abs(x[0]) <= pp.stroke
        assert pp.v01 + pp.area * x[0] > 0.0 and pp.v02 - pp.area * x[0] > 0.0
        lo_seen, hi_seen = min(lo_seen, x[2], x[3]), max(hi_seen, x[2], x[3])
    if abs(u_cmd) >= 1000.0 or v0 != 0.0:
        # the extremes are actually reached: the projection is exercised, not idle
        assert lo_seen == pr and hi_seen == 7e6


def test_end_stop_is_inelastic():
    pp = PlantParams()
    p, dist = pp.to_array(), Disturbance().to_array()
    work = new_work()
    x = np.array([0.0, 0.0, 3.5e6, 3.5e6, 0.0])
    for k in range(2000):
        advance_period(k * 1e-3, x, 1000.0, 10, 1e-4, p, dist, work)
    assert x[0] == pp.stroke and x[1] == 0.0
    for k in range(2000):
        advance_period(k * 1e-3, x, -1000.0, 10, 1e-4, p, dist, work)
    assert x[0] == -pp.stroke and x[1] == 0.0


def test_project_state():
    p = PlantParams(return_pressure=1e5).to_array()
    x = np.array([2.0, 0.5, 8e6, -1.0, 3.0])
    assert project_state(x, -4.0, p) == STATUS_OK
    np.testing.assert_array_equal(x, [1.5, 0.0, 7e6, 1e5, -4.0])  # ideal valve: uv follows u_cmd
    x = np.array([-2.0, -0.5, 1e6, 1e6, 3.0])
    project_state(x, -4.0, PlantParams(valve_bandwidth_hz=50.0).to_array())
    np.testing.assert_array_equal(x, [-1.5, 0.0, 1e6, 1e6, 3.0])  # a lagging spool keeps its state
    for bad in (math.nan, math.inf):
        assert project_state(np.array([0.0, bad, 1e6, 1e6, 0.0]), 0.0, p) == STATUS_NUMERICAL


def test_numerical_failure_restores_last_finite_state():
    p, dist = PlantParams().to_array(), Disturbance().to_array()
    work = new_work()
    x = np.array([0.1, 0.2, 3e6, 4e6, 0.0])
    x_before = x.copy()
    assert advance_period(0.0, x, math.nan, 10, 1e-4, p, dist, work) == STATUS_NUMERICAL
    np.testing.assert_array_equal(x, x_before)


def test_valve_lag_follows_first_order():
    """With the flows' effect irrelevant, the spool state obeys uv(t) = u (1 - exp(-2 pi f t))."""
    f = 50.0
    p, dist = PlantParams(valve_bandwidth_hz=f).to_array(), Disturbance().to_array()
    work = new_work()
    x = np.array([0.0, 0.0, 3.5e6, 3.5e6, 0.0])
    for k in range(20):
        advance_period(k * 1e-3, x, 2.0, 10, 1e-4, p, dist, work)
    assert x[4] == pytest.approx(2.0 * (1.0 - math.exp(-2 * math.pi * f * 0.02)), rel=1e-8)


def test_ideal_plant_loop_is_the_general_loop():
    """advance_period runs a branch-free copy of the loop for a plant without valve lag and
    friction (general=False); on such a plant it is bit for bit the general loop."""
    p, dist = PlantParams().to_array(), PAPER_DISTURBANCE.to_array()
    xa = np.array([0.01, 0.05, 3.1e6, 3.9e6, 0.0])
    xb = xa.copy()
    wa, wb = new_work(), new_work()
    for k in range(200):
        u = 2.0 * math.sin(0.05 * k)
        assert advance_period(k * 1e-3, xa, u, 10, 1e-4, p, dist, wa) == STATUS_OK
        assert rk4_period(k * 1e-3, xb, u, 10, 1e-4, p, dist, wb, True) == STATUS_OK
    np.testing.assert_array_equal(xa, xb)
    assert xa[0] != 0.01  # the plant moved


def test_friction_is_integrated():
    """With Coulomb friction on, advance_period takes the general loop: the piston moves less."""
    dist = Disturbance().to_array()
    ends = []
    for fc in (0.0, 200.0):
        p = PlantParams(coulomb_force=fc).to_array()
        x = np.array([0.0, 0.0, 3.5e6, 3.5e6, 0.0])
        work = new_work()
        for k in range(100):
            advance_period(k * 1e-3, x, 0.5, 10, 1e-4, p, dist, work)
        ends.append(x[0])
    assert 0.0 < ends[1] < ends[0]
