"""The plant's equations (paper eqs. 1-8) and their fixed-step integration.

State x = [y (m), v (m/s), P1 (Pa), P2 (Pa), uv (V)], uv being the valve's effective command (the
spool position in volts; equal to the commanded voltage when the valve is ideal).

    m dv/dt = A (P1 - P2) - B(t) v - Ff(v) + d1(t)
    dP1/dt  = be(t)/V1 (-A v - Ct PL + Q1 + q1),  dP2/dt = be(t)/V2 (A v + Ct PL - Q2 - q2)
    Q1 = ku uv R1, Q2 = ku uv R2, R from the sign of uv (eq. 3-5)

Pressure range. An orifice's square root is taken of the *clamped* pressure drop max(dp, 0), and
after every RK4 sub-step the pressures are projected back into [Pr, Ps]. The projection acts like
the relief and anti-cavitation valves of a real circuit; without it, compression of a chamber by
the piston alone (the -A v term) could push a pressure past Ps. Tested in tests/test_dynamics.py.

End stops. |y| <= stroke is an inelastic stop (y clamped, v set to 0), so chamber volumes stay
positive whatever the input; the output bounds lie inside the stroke, so an episode ends on its
constraint before a stop is reached.

Integration: classic RK4 at sub-step h under a zero-order-hold command over the control period.
"""

from __future__ import annotations

import math

from hydro_env.disturbance import disturbance_eval
from hydro_env.jit import njit
from hydro_env.params import (
    P_A,
    P_B,
    P_BE,
    P_CT,
    P_FC,
    P_FS,
    P_FSMOOTH,
    P_FV,
    P_KU,
    P_M,
    P_PR,
    P_PS,
    P_STROKE,
    P_V01,
    P_V02,
    P_VALVE_HZ,
    P_VS,
)

N_STATE = 5
WORK_ROWS = 7
STATUS_OK = 0
STATUS_NUMERICAL = 1


@njit
def orifice_roots(u, p1, p2, ps, pr):
    """(R1, R2) of eq. 5 for a command of sign u, with pressure drops clamped at zero."""
    if u >= 0.0:
        return math.sqrt(max(ps - p1, 0.0)), math.sqrt(max(p2 - pr, 0.0))
    return math.sqrt(max(p1 - pr, 0.0)), math.sqrt(max(ps - p2, 0.0))


@njit
def friction_force(v, p):
    """Coulomb + Stribeck + viscous friction [N], smoothed by tanh(v / friction_velocity)."""
    fc = p[P_FC]
    fs = p[P_FS]
    f = p[P_FV] * v
    if fc > 0.0 or fs > 0.0:
        sgn = math.tanh(v / p[P_FSMOOTH])
        level = fc
        if fs > 0.0:
            r = v / p[P_VS]
            level = fc + (fs - fc) * math.exp(-r * r)
        f += level * sgn
    return f


@njit
def plant_rhs(t, x, u_cmd, p, dist, dbuf, dx):
    """dx[:] = dx/dt at time t for the commanded voltage u_cmd (held)."""
    disturbance_eval(dist, t, dbuf)
    plant_rhs_with(x, u_cmd, p, dbuf, dx)


@njit
def plant_rhs_with(x, u_cmd, p, dbuf, dx):
    """dx[:] = dx/dt given the disturbance values dbuf (from disturbance_eval at that time)."""
    y, v, p1, p2, uv = x[0], x[1], x[2], x[3], x[4]
    ps, pr, a = p[P_PS], p[P_PR], p[P_A]
    p1 = min(max(p1, pr), ps)
    p2 = min(max(p2, pr), ps)
    lag = p[P_VALVE_HZ] > 0.0
    u = uv if lag else u_cmd
    r1, r2 = orifice_roots(u, p1, p2, ps, pr)
    ku = p[P_KU]
    q1 = ku * u * r1
    q2 = ku * u * r2
    v1 = p[P_V01] + a * y
    v2 = p[P_V02] - a * y
    be = p[P_BE] * dbuf[1]
    pl = p1 - p2
    ct = p[P_CT]
    dx[0] = v
    dx[1] = (a * pl - p[P_B] * dbuf[0] * v - friction_force(v, p) + dbuf[2]) / p[P_M]
    dx[2] = be / v1 * (-a * v - ct * pl + q1 + dbuf[3])
    dx[3] = be / v2 * (a * v + ct * pl - q2 - dbuf[4])
    dx[4] = 2.0 * math.pi * p[P_VALVE_HZ] * (u_cmd - uv) if lag else 0.0


@njit
def project_state(x, u_cmd, p):
    """Keep pressures in [Pr, Ps] and y within the stroke; return STATUS_NUMERICAL on non-finite x."""
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return STATUS_NUMERICAL
    x[2] = min(max(x[2], p[P_PR]), p[P_PS])
    x[3] = min(max(x[3], p[P_PR]), p[P_PS])
    stroke = p[P_STROKE]
    if x[0] > stroke:
        x[0] = stroke
        x[1] = min(x[1], 0.0)
    elif x[0] < -stroke:
        x[0] = -stroke
        x[1] = max(x[1], 0.0)
    if p[P_VALVE_HZ] <= 0.0:
        x[4] = u_cmd
    return STATUS_OK


@njit
def rk4_substep(t, x, u_cmd, h, p, dist, work):
    """One classic RK4 step of size h [s] in place on x; work is a (WORK_ROWS, N_STATE) scratch.

    The disturbances are evaluated once at t + h/2 for the two middle stages (the same values a
    per-stage evaluation gives, at half the cost of their sin/cos).
    """
    k1, k2, k3, k4, xt, dbuf = work[0], work[1], work[2], work[3], work[4], work[5]
    n = x.shape[0]
    plant_rhs(t, x, u_cmd, p, dist, dbuf, k1)
    for i in range(n):
        xt[i] = x[i] + 0.5 * h * k1[i]
    disturbance_eval(dist, t + 0.5 * h, dbuf)
    plant_rhs_with(xt, u_cmd, p, dbuf, k2)
    for i in range(n):
        xt[i] = x[i] + 0.5 * h * k2[i]
    plant_rhs_with(xt, u_cmd, p, dbuf, k3)
    for i in range(n):
        xt[i] = x[i] + h * k3[i]
    plant_rhs(t + h, xt, u_cmd, p, dist, dbuf, k4)
    for i in range(n):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit
def advance_period(t0, x, u_cmd, n_sub, h, p, dist, work):
    """Integrate one control period (n_sub RK4 sub-steps of h) under the held command u_cmd.

    Returns STATUS_OK or STATUS_NUMERICAL; on failure x is restored to the last finite state.
    """
    backup = work[6]
    for k in range(n_sub):
        backup[:] = x
        rk4_substep(t0 + k * h, x, u_cmd, h, p, dist, work)
        status = project_state(x, u_cmd, p)
        if status != STATUS_OK:
            x[:] = backup
            return status
    return STATUS_OK
