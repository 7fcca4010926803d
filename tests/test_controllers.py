"""The control laws: errors shrink on the nominal plant, ablation flags remove their terms, and a
short Example 1 run keeps the bounds."""

from __future__ import annotations

import numpy as np
import pytest

from agents.c1 import (
    S_CHI2,
    S_CHI3,
    S_I1,
    S_I2,
    S_I3,
    S_M2,
    S_M3,
    S_N1,
    S_N2,
    S_P,
    S_Z1,
    S_Z2,
    S_Z3,
)
from agents.controller import CONTROLLERS, make_controller
from agents.rollout import L_E, L_U, rollout
from hydro_env.disturbance import Disturbance
from hydro_env.scenarios import make_scenario

NOMINAL = {"disturbance": Disturbance()}  # the exact model: no time-varying terms, no disturbance


def _at(tr, t, dt):
    return tr[L_E][int(round(t / dt))]


def test_c1_lyapunov_function_shrinks_by_tp():
    """V = (v1^2 + v2^2 + v3^2) / 2 from x1(0) = 0.3 m: measured 283 -> 2.6e-6 at tP = 1 s."""
    sc = make_scenario("example2", **NOMINAL)
    tr = rollout(make_controller("C1", sc), sc, y0=0.3, duration=1.0)
    d = tr.diag[: tr.n_steps + 1]
    v = 0.5 * ((d[:, S_Z1] - d[:, S_I1]) ** 2 + (d[:, S_Z2] - d[:, S_I2]) ** 2
               + (d[:, S_Z3] - d[:, S_I3]) ** 2)
    k = [int(round(t / sc.control_period)) for t in (0.1, 0.25, 0.5, 1.0)]
    assert v[k[0]] < 1e-2 * v[0]
    assert v[k[1]] < v[k[0]] and v[k[2]] < v[k[1]] and v[k[3]] < v[k[2]]
    assert v[k[3]] < 1e-7 * v[0]
    assert abs(_at(tr, 1.0, sc.control_period)) < 1e-4 < 0.3


@pytest.mark.parametrize("name", ["C3", "C4", "C5"])
def test_ablations_error_shrinks(name):
    """Measured |e|: 0.3 m at 0, about 1e-3 m at 1 s and below 2e-3 m at 3 s for C3-C5."""
    sc = make_scenario("example2", **NOMINAL)
    tr = rollout(make_controller(name, sc), sc, y0=0.3, duration=3.0)
    assert not tr.violated
    assert abs(_at(tr, 1.0, sc.control_period)) < 0.01 * 0.3
    assert np.abs(tr[L_E][int(2.5 / sc.control_period):]).max() < 0.03 * 0.3


def test_c2_error_shrinks():
    """Measured |e|: 0.1 m at 0, 0.031 m at 4 s, below 0.034 m over 4-6 s (nominal plant)."""
    sc = make_scenario("example1", **NOMINAL)
    tr = rollout(make_controller("C2", sc), sc, y0=0.1, duration=6.0)
    assert not tr.violated
    assert np.abs(tr[L_E][int(4.0 / sc.control_period):]).max() < 0.5 * 0.1


def test_pid_error_shrinks():
    """Measured |e|: 0.05 m at 0, 0.013 m at 2 s, 0.0066 m at 3 s (nominal plant, no noise)."""
    sc = make_scenario("example3", sigma_y=0.0, sigma_v=0.0, sigma_p1=0.0, sigma_p2=0.0, **NOMINAL)
    tr = rollout(make_controller("PID", sc), sc, y0=0.05, duration=3.0)
    e = np.abs(tr[L_E])
    assert e[int(2.0 / sc.control_period)] < 0.5 * e[0]
    assert e[int(3.0 / sc.control_period)] < 0.2 * e[0]


def test_c3_has_no_prescribed_time_function():
    sc = make_scenario("example1")
    c1 = rollout(make_controller("C1", sc), sc, duration=2.0)
    c3 = rollout(make_controller("C3", sc), sc, duration=2.0)
    assert np.all(c3.diag[1:, S_P] == 1.0)
    assert c1.diag[1, S_P] < 1.0 and c1.diag[-1, S_P] == pytest.approx(10.0)


def test_c4_has_no_smooth_robust_terms():
    sc = make_scenario("example1")
    c3 = rollout(make_controller("C3", sc), sc, duration=1.0)
    c4 = rollout(make_controller("C4", sc), sc, duration=1.0)
    for col in (S_CHI2, S_CHI3, S_M2, S_M3):
        assert np.all(c4.diag[:, col] == 0.0)
    assert np.abs(c3.diag[:, S_CHI3]).max() > 0.0 and c3.diag[-1, S_M3] > 0.0


def test_c5_has_no_auxiliary_system():
    sc = make_scenario("example1")
    c4 = rollout(make_controller("C4", sc), sc, duration=1.0)
    c5 = rollout(make_controller("C5", sc), sc, duration=1.0)
    for col in (S_I1, S_I2, S_I3, S_N1, S_N2):
        assert np.all(c5.diag[:, col] == 0.0)
    assert np.abs(c4.diag[:, S_I2]).max() > 0.0 and c4.diag[-1, S_N2] > 0.0


def test_short_example1_run_keeps_bounds_and_converges_by_tp():
    """2 s of Example 1 (0.1 ms control): measured |e(tP)| = 2.8e-4 m; threshold 1e-3 m."""
    sc = make_scenario("example1")
    tr = rollout(make_controller("C1", sc), sc, duration=2.0)
    assert tr.status == 0 and tr.n_steps == 20_000
    assert abs(_at(tr, 1.0, sc.control_period)) < 1e-3
    assert np.abs(tr[L_E][int(1.0 / sc.control_period):]).max() < 1e-3


@pytest.mark.parametrize("name", CONTROLLERS)
def test_reset_clears_state_and_repeats(name):
    sc = make_scenario("example3")
    c = make_controller(name, sc)
    a = rollout(c, sc, duration=0.3)
    b = rollout(c, sc, duration=0.3)
    assert np.array_equal(a.log, b.log)
    assert np.all(np.isfinite(a[L_U]))


def test_controllers_get_the_nominal_plant_not_the_true_one():
    sc = make_scenario("mismatch")
    c = make_controller("C1", sc)
    assert np.array_equal(c.nominal, sc.plant.to_array())
    assert not np.array_equal(c.nominal, sc.true_plant.to_array())


def test_unknown_controller_and_gain_are_rejected():
    with pytest.raises(ValueError, match="C9"):
        make_controller("C9")
    with pytest.raises(ValueError, match="k1"):
        make_controller("C1", k1=-1.0)
    with pytest.raises(TypeError):
        make_controller("C1", not_a_gain=1.0)
