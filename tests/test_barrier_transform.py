"""The nonlinear conversion zeta(y; F1, F2) of eqs. 9-10: dzeta/dt = mu1 dy/dt + mu2, by differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.barrier_transform import clamp_inside, zeta_mu
from hydro_env.scenario import sine_bounds

BOUNDS = sine_bounds((0.3, 0.1, 0.5 * math.pi), (0.4, 0.1, math.pi))  # example 3's


def _traj(t: float) -> tuple[float, float]:
    """A y(t) that sweeps most of the moving admissible band, and its rate."""
    f1, _, f2, _ = BOUNDS(t)
    mid, half = 0.5 * (f2 - f1), 0.5 * (f1 + f2)
    s = 0.9 * math.sin(2.3 * t + 0.4)
    y = mid + half * s
    # d/dt by hand: mid' = (F2' - F1')/2, half' = (F1' + F2')/2
    _, df1, _, df2 = BOUNDS(t)
    dy = 0.5 * (df2 - df1) + 0.5 * (df1 + df2) * s + half * 0.9 * 2.3 * math.cos(2.3 * t + 0.4)
    return y, dy


def _zeta_at(t: float) -> float:
    y, _ = _traj(t)
    f1, df1, f2, df2 = BOUNDS(t)
    return zeta_mu(y, f1, df1, f2, df2)[0]


def test_dzeta_dt_by_central_differences_with_moving_bounds():
    h = 1e-6
    n_checked = 0
    for t in np.linspace(0.05, 6.0, 240):
        y, dy = _traj(t)
        f1, df1, f2, df2 = BOUNDS(t)
        assert -f1 < y < f2
        zeta, mu1, mu2 = zeta_mu(y, f1, df1, f2, df2)
        fd = (_zeta_at(t + h) - _zeta_at(t - h)) / (2 * h)
        assert mu1 * dy + mu2 == pytest.approx(fd, rel=1e-6, abs=1e-6)
        n_checked += abs(mu2) > 1e-2  # the bound-motion term matters along this path
    assert n_checked > 100


def test_mu2_sign_matters():
    """Flipping the sign of mu2 (the extraction's lost minus) breaks the identity."""
    t, h = 1.3, 1e-6
    y, dy = _traj(t)
    f1, df1, f2, df2 = BOUNDS(t)
    _, mu1, mu2 = zeta_mu(y, f1, df1, f2, df2)
    fd = (_zeta_at(t + h) - _zeta_at(t - h)) / (2 * h)
    assert abs(mu2) > 1e-2 * abs(fd)
    assert abs(mu1 * dy - mu2 - fd) > 1e3 * abs(mu1 * dy + mu2 - fd)


def test_zeta_values_and_monotonicity():
    f1, f2 = 0.3, 0.5
    ys = np.linspace(-f1 + 1e-3, f2 - 1e-3, 501)
    z = np.array([zeta_mu(y, f1, 0.0, f2, 0.0)[0] for y in ys])
    assert np.all(np.diff(z) > 0.0)
    assert zeta_mu(0.0, f1, 0.1, f2, -0.2) == (0.0, pytest.approx(1.0 / (f1 * f2)), 0.0)
    assert zeta_mu(0.1, f1, 0.0, f2, 0.0)[0] == pytest.approx(0.1 / (0.4 * 0.4))
    # mu1 = dzeta/dy at fixed bounds
    for y in (-0.29, -0.1, 0.2, 0.49):
        h = 1e-7
        fd = (zeta_mu(y + h, f1, 0, f2, 0)[0] - zeta_mu(y - h, f1, 0, f2, 0)[0]) / (2 * h)
        assert zeta_mu(y, f1, 0.0, f2, 0.0)[1] == pytest.approx(fd, rel=1e-5)
    # zeta grows without bound at either constraint
    assert zeta_mu(f2 - 1e-9, f1, 0, f2, 0)[0] > 1e8 and zeta_mu(-f1 + 1e-9, f1, 0, f2, 0)[0] < -1e8


def test_clamp_inside():
    f1, f2 = 0.3, 0.5
    for y in (-0.2, 0.0, 0.49):
        assert clamp_inside(y, f1, f2) == y
    for y in (0.6, 0.5, -0.3, -5.0):
        c = clamp_inside(y, f1, f2)
        assert -f1 < c < f2
        assert math.isfinite(zeta_mu(c, f1, 0.0, f2, 0.0)[0])
    assert clamp_inside(0.6, f1, f2) == pytest.approx(f2 - 1e-6 * (f1 + f2))
