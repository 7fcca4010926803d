"""The plant in the paper's controller coordinates (eq. 6): x1 = y, x2 = v, x3 = A (P1 - P2) / m.

    dx1/dt = x2
    dx2/dt = x3 - th2 x2 + phi2,          th2 = B/m, phi2 = (d1 - Ff)/m
    dx3/dt = g3 u - xi3 - th3 x3 + phi3
    g3   = (A be ku / m) (R1/V1 + R2/V2)  (>= 0; R1, R2 follow the sign of u)
    xi3  = (A^2 be / m) (1/V1 + 1/V2) x2
    th3  = be Ct (1/V1 + 1/V2)
    phi3 = (A be / m) (q1/V1 + q2/V2)

The paper's listing of th2 is the xi3 coefficient; th2 = B/m follows from eq. 1. These functions are
what model-based controllers evaluate with their nominal parameters; tests check them against the
pressure form in :mod:`hydro_env.dynamics`.
"""

from __future__ import annotations

from hydro_env.dynamics import orifice_roots
from hydro_env.jit import njit
from hydro_env.params import P_A, P_B, P_BE, P_CT, P_KU, P_M, P_PR, P_PS, P_V01, P_V02


@njit
def chamber_volumes(y, p):
    return p[P_V01] + p[P_A] * y, p[P_V02] - p[P_A] * y


@njit
def x3_of(p1, p2, p):
    """x3 = A (P1 - P2) / m [m/s^2]."""
    return p[P_A] * (p1 - p2) / p[P_M]


@njit
def g3_of(u_sign, y, p1, p2, p, min_drop):
    """Input gain g3 [m/s^3/V] for a command of sign u_sign; drops floored at min_drop [Pa] (>= 0)."""
    ps, pr = p[P_PS], p[P_PR]
    r1, r2 = orifice_roots(u_sign, p1, p2, ps, pr)
    rmin = min_drop ** 0.5
    v1, v2 = chamber_volumes(y, p)
    return p[P_A] * p[P_BE] * p[P_KU] / p[P_M] * (max(r1, rmin) / v1 + max(r2, rmin) / v2)


@njit
def xi3_of(y, v, p):
    v1, v2 = chamber_volumes(y, p)
    return p[P_A] ** 2 * p[P_BE] / p[P_M] * (1.0 / v1 + 1.0 / v2) * v


@njit
def th3_of(y, p):
    v1, v2 = chamber_volumes(y, p)
    return p[P_BE] * p[P_CT] * (1.0 / v1 + 1.0 / v2)


@njit
def th2_of(p):
    return p[P_B] / p[P_M]
