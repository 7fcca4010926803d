"""The controllers' own state updates against closed forms and finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from agents.integrators import exp_step, filter_step
from agents.prescribed_time import prescribed_time


@pytest.mark.parametrize("a", [0.0, 1e-12, 5.0, 3000.0])
def test_exp_step_is_the_exact_solution(a):
    x0, r, dt = 0.7, -2.5, 1e-3
    sol = solve_ivp(lambda t, x: -a * x + r, (0, dt), [x0], rtol=1e-12, atol=1e-15, method="DOP853")
    assert exp_step(x0, a, r, dt) == pytest.approx(sol.y[0, -1], rel=1e-9, abs=1e-14)


def test_exp_step_is_stable_where_euler_is_not():
    x = 1.0
    for _ in range(100):
        x = exp_step(x, 3000.0, 0.0, 1e-3)
    assert 0.0 <= x < 1e-100
    euler = (1.0 - 3000.0 * 1e-3) ** 100
    assert abs(euler) > 1e29


@pytest.mark.parametrize("a", [30.0, 3000.0])
def test_filter_mean_slope_tracks_a_ramp(a):
    """For a ramp input the mean slope equals the ramp rate once settled, even for a dt = 3."""
    dt, rate = 1e-3, 2.0
    xf = 0.0
    for k in range(5000):
        xf, slope = filter_step(xf, rate * k * dt, a, dt)
    assert slope == pytest.approx(rate, rel=1e-6)
    # the pointwise derivative -a (xf - target) overestimates it by a dt / (1 - exp(-a dt))
    target = rate * 5000 * dt
    pointwise = -a * (xf - target)
    assert pointwise == pytest.approx(rate * a * dt / (1 - math.exp(-a * dt)), rel=1e-6)


def test_filter_step_small_a_matches_continuous_derivative():
    xf, slope = filter_step(1.0, 0.0, 1e-12, 1e-3)
    assert slope == pytest.approx(-1e-12)


def test_prescribed_time_function_and_derivative():
    t_p, eta, bf = 1.0, 1.0, 0.1
    p0, _ = prescribed_time(0.0, t_p, eta, bf)
    assert p0 == pytest.approx(eta / (t_p ** 2 + bf))
    assert prescribed_time(1.5, t_p, eta, bf) == (pytest.approx(10.0), 0.0)
    for t in np.linspace(0.05, 0.95, 7):
        h = 1e-6
        fd = (prescribed_time(t + h, t_p, eta, bf)[0] - prescribed_time(t - h, t_p, eta, bf)[0]) / (2 * h)
        assert prescribed_time(t, t_p, eta, bf)[1] == pytest.approx(fd, rel=1e-6)
