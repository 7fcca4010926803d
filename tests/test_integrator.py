"""The fixed-step RK4 of hydro_env.dynamics.advance_period against scipy's adaptive DOP853."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hydro_env.core import new_work
from hydro_env.dynamics import advance_period
from hydro_env.params import PlantParams
from hydro_env.scenarios import PAPER_DISTURBANCE
from tests.reference_model import rhs_by_hand

DT = 1e-3
N_PERIODS = 500  # 0.5 s


def _zoh_inputs(seed: int) -> np.ndarray:
    """A piecewise-constant command: a 0.3 V, 3 Hz sine plus a random 0.2 V value per period."""
    rng = np.random.default_rng(seed)
    t = np.arange(N_PERIODS) * DT
    return 0.3 * np.sin(2 * np.pi * 3.0 * t) + rng.uniform(-0.2, 0.2, N_PERIODS)


def _rk4_run(pp: PlantParams, x0: np.ndarray, u: np.ndarray, n_sub: int) -> np.ndarray:
    p, d = pp.to_array(), PAPER_DISTURBANCE.to_array()
    x, work = x0.copy(), new_work()
    out = [x.copy()]
    for k, uk in enumerate(u):
        assert advance_period(k * DT, x, uk, n_sub, DT / n_sub, p, d, work) == 0
        out.append(x.copy())
    return np.array(out)


def _reference_run(pp: PlantParams, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """DOP853 period by period (the input jumps at period boundaries), on the hand-written rhs."""
    x = x0.copy()
    out = [x.copy()]
    for k, uk in enumerate(u):
        sol = solve_ivp(lambda t, s, uk=uk: rhs_by_hand(pp, PAPER_DISTURBANCE, t, s, uk),
                        (k * DT, (k + 1) * DT), x, method="DOP853", rtol=1e-11,
                        atol=[1e-14, 1e-13, 1e-6, 1e-6, 1e-12])
        assert sol.success
        x = sol.y[:, -1]
        if pp.valve_bandwidth_hz <= 0.0:
            x[4] = uk
        out.append(x.copy())
    return np.array(out)


@pytest.mark.parametrize("valve_hz,bound_y", [(0.0, 1e-10), (100.0, 1e-8)])
def test_rk4_matches_dop853(valve_hz, bound_y):
    """RK4 (0.1 ms sub-steps, 1 ms ZOH) against DOP853 (rtol 1e-11) over 0.5 s with the paper's
    time-varying B(t), be(t), d1(t), q1(t), q2(t), on the hand-written rhs of tests/reference_model.py.

    Measured (numpy 2.4, scipy 1.17, x86-64): largest |y_rk4 - y_dop853| = 7.0e-15 m with the ideal
    valve (bound 1e-10 m) and 1.8e-9 m with a 100 Hz valve lag (bound 1e-8 m). With the lag the
    spool state crosses zero inside a period, where the orifice roots switch branch (a kink in the
    rhs) and RK4 loses its order locally; with the ideal valve the switch falls on period boundaries.
    """
    pp = PlantParams(valve_bandwidth_hz=valve_hz)
    x0 = np.array([0.05, 0.0, 3.6e6, 3.4e6, 0.0])
    u = _zoh_inputs(5)
    rk4 = _rk4_run(pp, x0, u, n_sub=10)
    ref = _reference_run(pp, x0, u)
    # the projection onto [Pr, Ps] and the end stops never act: this compares the pure ODE
    assert np.all((ref[:, 2:4] > 1e5) & (ref[:, 2:4] < 6.9e6)) and np.all(np.abs(ref[:, 0]) < 1.0)
    assert np.ptp(ref[:, 0]) > 0.01  # the cylinder actually moves
    dev_y = np.max(np.abs(rk4[:, 0] - ref[:, 0]))
    dev_v = np.max(np.abs(rk4[:, 1] - ref[:, 1]))
    dev_p = np.max(np.abs(rk4[:, 2:4] - ref[:, 2:4]))
    print(f"valve {valve_hz} Hz: max |dy| = {dev_y:.3g} m, |dv| = {dev_v:.3g} m/s, |dP| = {dev_p:.3g} Pa")
    assert dev_y < bound_y
    assert dev_v < 10 * bound_y
    assert dev_p < 1e8 * bound_y


def test_rk4_is_fourth_order():
    """Halving the sub-step cuts the error about 16-fold (coarse steps: error far above round-off)."""
    pp = PlantParams()
    x0 = np.array([0.05, 0.0, 3.6e6, 3.4e6, 0.0])
    u = _zoh_inputs(6)[:100]
    ref = _reference_run(pp, x0, u)[-1]
    errs = [np.abs(_rk4_run(pp, x0, u, n_sub=n)[-1] - ref)[2] for n in (1, 2, 4)]
    print("RK4 P1 errors at h = 1, 0.5, 0.25 ms:", errs)
    for coarse, fine in zip(errs, errs[1:]):
        assert 10.0 < coarse / fine < 25.0
