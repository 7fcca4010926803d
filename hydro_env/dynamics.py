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
The integrator keeps the state in scalars (no array traffic on the critical path) and takes the
disturbances from phasors rotated from node to node (hydro_env.disturbance), so one period costs
about 8 sin/cos plus 4 n_sub evaluations of :func:`plant_derivatives`, the one implementation of
the right-hand side.
"""

from __future__ import annotations

import math

from hydro_env.disturbance import (
    N_DIST,
    PHASOR_SHAPE,
    disturbance_eval,
    disturbance_from_phasors,
    phasors_advance,
    phasors_start,
)
from hydro_env.jit import njit
from hydro_env.params import (
    N_PLANT,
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
from hydro_env.termination import STATUS_NUMERICAL, STATUS_OK

# the true state x, in SI units: position [m], velocity [m/s], chamber pressures [Pa], valve command [V]
STATE_FIELDS = ("y", "v", "p1", "p2", "uv")
N_STATE = len(STATE_FIELDS)
X_Y, X_V, X_P1, X_P2, X_UV = range(N_STATE)  # named after STATE_FIELDS
if (N_PLANT, N_DIST) != (17, 8):  # plant_tuple and rk4_period spell the entries out
    raise ImportError(f"hydro_env.dynamics expects 17 plant and 8 disturbance entries, the arrays "
                      f"have {N_PLANT} and {N_DIST}: update plant_tuple and rk4_period")
# the integrator's scratch: the disturbance phasors (hydro_env.disturbance.PHASOR_SHAPE)
WORK_SHAPE = PHASOR_SHAPE


@njit(inline="always")
def orifice_roots(u, p1, p2, ps, pr):
    """(R1, R2) of eq. 5 for a command of sign u, with pressure drops clamped at zero."""
    if u >= 0.0:
        return math.sqrt(max(ps - p1, 0.0)), math.sqrt(max(p2 - pr, 0.0))
    return math.sqrt(max(p1 - pr, 0.0)), math.sqrt(max(ps - p2, 0.0))


@njit(inline="always")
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


# compiled once and called (LLVM still inlines it): numba-level inlining typed its body eight times
# over in advance_period, 13 of the 32 s that a cold cache spent compiling the kernels
@njit
def plant_derivatives(y, v, p1, p2, uv, u_cmd, p, b_rel, be_rel, d1, q1, q2, general=True):
    """d/dt of (y, v, P1, P2, uv) for the held command u_cmd [V] and the disturbance values
    (B(t)/B, be(t)/be, d1 [N], q1, q2 [m^3/s]). Pressures are read clamped to [Pr, Ps].

    general=False skips the valve lag and the Coulomb/Stribeck branch (the same values when p has
    neither): a constant at each call site, it lets the compiler drop their branches and calls
    from the integration loop."""
    ps, pr, a = p[P_PS], p[P_PR], p[P_A]
    p1 = min(max(p1, pr), ps)
    p2 = min(max(p2, pr), ps)
    lag = general and p[P_VALVE_HZ] > 0.0
    u = uv if lag else u_cmd
    r1, r2 = orifice_roots(u, p1, p2, ps, pr)
    ku = p[P_KU]
    v1 = p[P_V01] + a * y
    v2 = p[P_V02] - a * y
    be = p[P_BE] * be_rel
    pl = p1 - p2
    ct = p[P_CT]
    ff = friction_force(v, p) if general else p[P_FV] * v
    dv = (a * pl - p[P_B] * b_rel * v - ff + d1) / p[P_M]
    # the orifice flow (behind a square root, the longest latency) is added last
    dp1 = be / v1 * ((-a * v - ct * pl + q1) + ku * u * r1)
    dp2 = be / v2 * ((a * v + ct * pl - q2) - ku * u * r2)
    du = 2.0 * math.pi * p[P_VALVE_HZ] * (u_cmd - uv) if lag else 0.0
    return v, dv, dp1, dp2, du


@njit
def plant_rhs(t, x, u_cmd, p, dist, dbuf, dx):
    """dx[:] = dx/dt at time t for the commanded voltage u_cmd (held); array form of
    :func:`plant_derivatives` with the disturbances evaluated at t (dbuf: 5 scratch floats)."""
    disturbance_eval(dist, t, dbuf)
    dx[0], dx[1], dx[2], dx[3], dx[4] = plant_derivatives(
        x[0], x[1], x[2], x[3], x[4], u_cmd, p, dbuf[0], dbuf[1], dbuf[2], dbuf[3], dbuf[4])


@njit(inline="always")
def project(y, v, p1, p2, uv, u_cmd, p):
    """Pressures into [Pr, Ps], y within the stroke (inelastic stop), uv = u_cmd for an ideal valve."""
    p1 = min(max(p1, p[P_PR]), p[P_PS])
    p2 = min(max(p2, p[P_PR]), p[P_PS])
    stroke = p[P_STROKE]
    if y > stroke:
        y = stroke
        v = min(v, 0.0)
    elif y < -stroke:
        y = -stroke
        v = max(v, 0.0)
    if p[P_VALVE_HZ] <= 0.0:
        uv = u_cmd
    return y, v, p1, p2, uv


@njit(inline="always")
def _finite(y, v, p1, p2, uv):
    return (math.isfinite(y) and math.isfinite(v) and math.isfinite(p1) and math.isfinite(p2)
            and math.isfinite(uv))


@njit
def project_state(x, u_cmd, p):
    """:func:`project` in place on x; STATUS_NUMERICAL (x untouched) when x is not finite."""
    if not _finite(x[0], x[1], x[2], x[3], x[4]):
        return STATUS_NUMERICAL
    x[0], x[1], x[2], x[3], x[4] = project(x[0], x[1], x[2], x[3], x[4], u_cmd, p)
    return STATUS_OK


@njit(inline="always")
def plant_tuple(p):
    """The plant array as a tuple: passed by value into the inlined stage functions, it keeps the
    parameters in registers and spares the array reference counting at every stage."""
    return (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11], p[12],
            p[13], p[14], p[15], p[16])


@njit
def advance_period(t0, x, u_cmd, n_sub, h, p, dist, work):
    """Integrate one control period from t0: n_sub classic RK4 sub-steps of h [s] under the held
    command u_cmd, each followed by :func:`project`. work: a WORK_SHAPE scratch (the cache of
    :func:`hydro_env.disturbance.phasors_start`).

    The disturbances are needed at the half-step nodes t0 + j h / 2; the two middle stages share
    theirs and a sub-step's end node is the next one's start. Returns STATUS_OK or
    STATUS_NUMERICAL; on failure x holds the last finite state (the start of the failing sub-step).
    """
    general = p[P_VALVE_HZ] > 0.0 or p[P_FC] > 0.0 or p[P_FS] > 0.0
    if general:
        return rk4_period(t0, x, u_cmd, n_sub, h, p, dist, work, True)
    return rk4_period(t0, x, u_cmd, n_sub, h, p, dist, work, False)


@njit(inline="always")
def rk4_period(t0, x, u_cmd, n_sub, h, p, dist, work, general):
    """The body of :func:`advance_period`; general: see :func:`plant_derivatives`."""
    ph, rot = phasors_start(dist, t0, 0.5 * h, work)
    p = plant_tuple(p)
    d = (dist[0], dist[1], dist[2], dist[3], dist[4], dist[5], dist[6], dist[7])
    hh = 0.5 * h
    h6 = h / 6.0
    b0, e0, f0, q10, q20 = disturbance_from_phasors(d, ph)
    y, v, p1, p2, uv = x[0], x[1], x[2], x[3], x[4]
    for _ in range(n_sub):
        ph = phasors_advance(ph, rot)
        bm, em, fm, q1m, q2m = disturbance_from_phasors(d, ph)
        ph = phasors_advance(ph, rot)
        b1, e1, f1, q11, q21 = disturbance_from_phasors(d, ph)
        k10, k11, k12, k13, k14 = plant_derivatives(y, v, p1, p2, uv, u_cmd, p,
                                                    b0, e0, f0, q10, q20, general)
        k20, k21, k22, k23, k24 = plant_derivatives(
            y + hh * k10, v + hh * k11, p1 + hh * k12, p2 + hh * k13, uv + hh * k14, u_cmd, p,
            bm, em, fm, q1m, q2m, general)
        k30, k31, k32, k33, k34 = plant_derivatives(
            y + hh * k20, v + hh * k21, p1 + hh * k22, p2 + hh * k23, uv + hh * k24, u_cmd, p,
            bm, em, fm, q1m, q2m, general)
        k40, k41, k42, k43, k44 = plant_derivatives(
            y + h * k30, v + h * k31, p1 + h * k32, p2 + h * k33, uv + h * k34, u_cmd, p,
            b1, e1, f1, q11, q21, general)
        ny = y + h6 * (k10 + 2.0 * k20 + 2.0 * k30 + k40)
        nv = v + h6 * (k11 + 2.0 * k21 + 2.0 * k31 + k41)
        np1 = p1 + h6 * (k12 + 2.0 * k22 + 2.0 * k32 + k42)
        np2 = p2 + h6 * (k13 + 2.0 * k23 + 2.0 * k33 + k43)
        nuv = uv + h6 * (k14 + 2.0 * k24 + 2.0 * k34 + k44)
        if not _finite(ny, nv, np1, np2, nuv):
            x[0], x[1], x[2], x[3], x[4] = y, v, p1, p2, uv
            return STATUS_NUMERICAL
        y, v, p1, p2, uv = project(ny, nv, np1, np2, nuv, u_cmd, p)
        b0, e0, f0, q10, q20 = b1, e1, f1, q11, q21
    x[0], x[1], x[2], x[3], x[4] = y, v, p1, p2, uv
    return STATUS_OK
