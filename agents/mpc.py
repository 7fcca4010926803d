"""MPC, MPC-adaptive and MPC-oracle: offset-free nonlinear model predictive control by real-time
iteration.

Per control period (docs/mpc.md gives the reasons and the measurements):

1. An extended Kalman filter on z = [y, v, P1, P2, uv, dF, dq1, dq2] (the plant state, the valve
   command uv, and constant-in-model disturbances: a force [N] on the piston and flows [m^3/s] into
   chamber 1 and out of chamber 2, random walks) predicts with the last applied command and corrects
   with the measured y, v, P1, P2. The disturbance states make the controller offset-free: friction,
   mismatch and the unknown d1, q1, q2 show up as dF, dq1, dq2 and the prediction includes them.
2. One Gauss-Newton (real-time) iteration of the multiple-shooting-free, condensed problem: the
   model (``hydro_env.dynamics.plant_derivatives``, the simulator's own right-hand side, with the
   controller's parameters) is integrated by RK4 along the previous solution shifted by one period,
   linearised by forward differences, and the quadratic programme in the N piecewise-constant commands

       min  sum_k wy (y_k - r_k)^2 + wv (v_k - dr_k)^2 + wu u_k^2 + wd (u_k - u_{k-1})^2
            + rho sum_k max(0, y_k - F2_k + margin) + max(0, -F1_k + margin - y_k)
       s.t. |u_k| <= u_limit

   is solved through its dual, a box-constrained QP (hard input rows, output rows bounded by rho:
   the exact L1 penalty, so it is always feasible), by warm-started coordinate descent. The reference
   and bounds over the horizon are the measurement's Taylor expansions (yd, dyd, ddyd; F, dF).
3. The first command is applied. A non-finite result gives C1-AW's command for that period
   (counted as a fallback); the solve time, sweeps and fallbacks are recorded per period.

``MPC`` uses the nominal plant without the fidelity options (no friction; a valve lag of its own,
``valve_bandwidth_hz``, 60 Hz) and no disturbance signals; ``MPC-oracle`` the condition's true plant
(mismatch, friction, valve lag) and its disturbance signals B(t), be(t), d1(t), q1(t), q2(t). The
oracle is a reference for what a perfect model gives, not a deployable controller. ``MPC-adaptive`` is the MPC
with a bank of models that differ in their valve lag, one EKF each, the QP on the member whose 20 ms
open-loop predictions fit the measurements best (:func:`bank_period`, docs/mpc.md).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from hydro_env.batch_kernel import all_finite
from hydro_env.dynamics import plant_derivatives
from hydro_env.jit import njit
from hydro_env.measurement import (
    M_DDYD,
    M_DF1,
    M_DF2,
    M_DYD,
    M_F1,
    M_F2,
    M_P1,
    M_P2,
    M_T,
    M_V,
    M_Y,
    M_YD,
    N_MEAS,
    measurement_finite,
)
from hydro_env.params import P_PR, P_PS, P_VALVE_HZ
from hydro_env.validation import check_choice, check_fields, check_nonnegative, check_positive, check_range

NX = 5   # model state: y, v, P1, P2, uv
ND = 3   # disturbance states: dF [N], dq1, dq2 [m^3/s]
NZ = NX + ND
SOLVERS = ("dual-cd",)
# MPCController.state: the estimate z, the last command, the last QP's sweeps and status, and the
# valve bandwidth [Hz] of the model the QP used (fixed, or the bank's chosen member)
S_Z, S_ULAST, S_SWEEPS, S_STATUS, S_VALVE = 0, NZ, NZ + 1, NZ + 2, NZ + 3
N_MPC_STATE = NZ + 4
# solve status
ST_OK, ST_MAX_ITER, ST_NONFINITE = 0, 1, 2
# scales of the estimator's state (its covariance is kept in these units) and finite-difference steps
Z_SCALE = np.array([1e-4, 1e-3, 1e4, 1e4, 1.0, 10.0, 1e-7, 1e-7])
FD_X = (1e-7, 1e-6, 1.0, 1.0, 1e-6)
FD_D = (1e-3, 1e-11, 1e-11)
FD_U = 1e-6


@dataclass(frozen=True)
class MPCParams:
    """Settings of the MPC (units SI; weights dimensionless on the scales given).

    horizon: shooting intervals N; interval: their length [s]; substep: the model's RK4 step upper
    bound [s] (intervals are split into ceil(interval / substep) steps); q_y, q_v: weights of the
    position error over ``y_scale`` [m] and the velocity error over ``v_scale`` [m/s] at each node;
    terminal: the last node's weight factor; r_u, r_du: weights of u and of its change over u_limit;
    penalty: the exact L1 penalty rho of an output-bound violation [cost/m]; margin: tightening of
    the bounds [m]; u_limit: input bound [V] (the scenario's u_max by default); solver: the QP solver
    (``dual-cd``); max_sweeps, tol: the solver's budget per period and its stopping tolerance
    (change of a constraint value over its scale); sigma_*: the estimator's measurement noise;
    w_*: its process noise per period (state: y, v, P, the valve command [V]; disturbances: force,
    flow);
    valve_bandwidth_hz: the first-order valve lag of the nominal model [Hz] (0: an ideal valve; the
    oracle ignores it and is told the condition's);
    valve_bank_hz: empty for one model; else a bank of models that differ only in their valve
    bandwidth [Hz] (0: ideal), one EKF each on the same measurements, the QP on the member whose
    open-loop predictions over windows of ``bank_window_s`` [s] fit the measurements best (a
    multiple-model adaptive controller scored by prediction error); it must hold
    valve_bandwidth_hz, the member an episode starts on;
    bank_memory_s: the time constant [s] of the exponentially forgotten mean of the log prediction
    errors;
    bank_switch_ratio: the QP moves to another member when that mean puts its prediction error
    (geometrically) below this fraction of the chosen member's.
    """

    horizon: int = 20
    interval: float = 2e-3
    substep: float = 2e-3
    q_y: float = 1.0
    q_v: float = 0.3
    terminal: float = 1.0
    r_u: float = 0.0
    r_du: float = 1e-3
    y_scale: float = 1e-4
    v_scale: float = 1e-3
    penalty: float = 1e10
    margin: float = 1e-3
    u_limit: float = 10.0
    solver: str = "dual-cd"
    max_sweeps: int = 100
    tol: float = 1e-6
    sigma_y: float = 2e-5
    sigma_v: float = 2e-4
    sigma_p: float = 2e3
    w_y: float = 1e-7
    w_v: float = 1e-5
    w_p: float = 1e2
    w_force: float = 1.0
    w_flow: float = 1e-8
    w_valve: float = 1e-3
    valve_bandwidth_hz: float = 60.0
    valve_bank_hz: tuple[float, ...] = ()
    bank_window_s: float = 0.02
    bank_memory_s: float = 0.5
    bank_switch_ratio: float = 0.5

    def __post_init__(self) -> None:
        check_fields(self)
        check_range("horizon", self.horizon, 1, 200)
        check_range("interval", self.interval, 1e-4, 0.1)
        check_range("substep", self.substep, 1e-5, 0.1)
        for name in ("q_y", "q_v", "terminal", "r_u", "r_du", "w_y", "w_v", "w_p", "w_force", "w_flow",
                     "w_valve"):
            object.__setattr__(self, name, check_range(name, getattr(self, name), 0.0, 1e12))
        if self.q_y + self.q_v + self.r_u + self.r_du == 0.0:
            raise ValueError("q_y = q_v = r_u = r_du = 0.0: at least one weight must be > 0")
        for name in ("y_scale", "v_scale", "u_limit", "sigma_y", "sigma_v", "sigma_p", "tol"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        object.__setattr__(self, "penalty", check_range("penalty", self.penalty, 0.0, 1e15, low_open=True))
        object.__setattr__(self, "margin", check_nonnegative("margin", self.margin))
        check_choice("solver", self.solver, SOLVERS)
        check_range("max_sweeps", self.max_sweeps, 1, 100_000)
        if self.valve_bandwidth_hz != 0.0:
            check_range("valve_bandwidth_hz", self.valve_bandwidth_hz, 0.5, 5000.0)
        for f in self.valve_bank_hz:
            if f != 0.0:
                check_range("valve_bank_hz member", f, 0.5, 5000.0)
        if len(set(self.valve_bank_hz)) != len(self.valve_bank_hz):
            raise ValueError(f"valve_bank_hz = {self.valve_bank_hz} repeats a member; members must differ")
        if self.valve_bank_hz and self.valve_bandwidth_hz not in self.valve_bank_hz:
            raise ValueError(f"valve_bandwidth_hz = {self.valve_bandwidth_hz} is not in valve_bank_hz = "
                             f"{self.valve_bank_hz}: the bank must hold the member an episode starts on")
        check_range("bank_window_s", self.bank_window_s, 1e-3, 1.0)
        check_range("bank_memory_s", self.bank_memory_s, self.bank_window_s, 100.0)
        check_range("bank_switch_ratio", self.bank_switch_ratio, 0.0, 1.0, low_open=True)

    def to_array(self) -> np.ndarray:
        n_sub = max(1, math.ceil(self.interval / self.substep - 1e-9))
        return np.array([self.horizon, self.interval, n_sub, self.q_y / self.y_scale ** 2,
                         self.q_v / self.v_scale ** 2, self.terminal, self.r_u / self.u_limit ** 2,
                         self.r_du / self.u_limit ** 2, self.penalty, self.margin, self.u_limit,
                         self.max_sweeps, self.tol, self.y_scale])


# MPCParams.to_array() slots
K_N, K_T, K_NSUB, K_WY, K_WV, K_TERM, K_WU, K_WD, K_RHO, K_MARGIN, K_UMAX, K_SWEEPS, K_TOL, K_YS = range(14)
K_DT = 14  # MPCController appends the control period


# ----------------------------------------------------------------------------- model
@njit
def model_step(x, u, t0, T, n_sub, p, dist, use_dist, off, out):
    """out[:5] = the model state after T [s] from x under the held command u: n_sub RK4 steps of
    plant_derivatives with the disturbance offsets off (dF, dq1, dq2) and, when use_dist, the
    scenario's disturbance signals (held over each step at its midpoint). Pressures are clamped."""
    h = T / n_sub
    y, v, p1, p2, uv = x[0], x[1], x[2], x[3], x[4]
    ps, pr = p[P_PS], p[P_PR]
    b = e = 1.0
    f = q1 = q2 = 0.0
    for i in range(n_sub):
        if use_dist:
            tm = t0 + (i + 0.5) * h
            b = 1.0 + dist[0] * math.sin(dist[1] * tm)
            e = 1.0 + dist[2] * math.sin(dist[3] * tm)
            f = dist[4] * math.sin(dist[5] * tm)
            q1 = dist[6] * math.sin(dist[7] * tm)
            q2 = dist[6] * math.cos(dist[7] * tm)
        fo, q1o, q2o = f + off[0], q1 + off[1], q2 + off[2]
        k10, k11, k12, k13, k14 = plant_derivatives(y, v, p1, p2, uv, u, p, b, e, fo, q1o, q2o, True)
        k20, k21, k22, k23, k24 = plant_derivatives(y + 0.5 * h * k10, v + 0.5 * h * k11, p1 + 0.5 * h * k12,
                                                    p2 + 0.5 * h * k13, uv + 0.5 * h * k14, u, p, b, e,
                                                    fo, q1o, q2o, True)
        k30, k31, k32, k33, k34 = plant_derivatives(y + 0.5 * h * k20, v + 0.5 * h * k21, p1 + 0.5 * h * k22,
                                                    p2 + 0.5 * h * k23, uv + 0.5 * h * k24, u, p, b, e,
                                                    fo, q1o, q2o, True)
        k40, k41, k42, k43, k44 = plant_derivatives(y + h * k30, v + h * k31, p1 + h * k32, p2 + h * k33,
                                                    uv + h * k34, u, p, b, e, fo, q1o, q2o, True)
        y += h / 6.0 * (k10 + 2.0 * k20 + 2.0 * k30 + k40)
        v += h / 6.0 * (k11 + 2.0 * k21 + 2.0 * k31 + k41)
        p1 = min(max(p1 + h / 6.0 * (k12 + 2.0 * k22 + 2.0 * k32 + k42), pr), ps)
        p2 = min(max(p2 + h / 6.0 * (k13 + 2.0 * k23 + 2.0 * k33 + k43), pr), ps)
        uv += h / 6.0 * (k14 + 2.0 * k24 + 2.0 * k34 + k44)
    out[0], out[1], out[2], out[3], out[4] = y, v, p1, p2, uv


@njit
def model_jacobian(x, u, t0, T, n_sub, p, dist, use_dist, off, xn, A, B, E):
    """xn = model_step(x, u), A = dxn/dx (5x5), B = dxn/du (5), E = dxn/d(off) (5x3) by forward
    differences (steps FD_X, FD_U, FD_D); E is skipped when it has no rows."""
    model_step(x, u, t0, T, n_sub, p, dist, use_dist, off, xn)
    xp = x.copy()
    tmp = np.empty(NX)
    for j in range(NX):
        hj = FD_X[j]
        xp[j] = x[j] + hj
        model_step(xp, u, t0, T, n_sub, p, dist, use_dist, off, tmp)
        xp[j] = x[j]
        for i in range(NX):
            A[i, j] = (tmp[i] - xn[i]) / hj
    model_step(x, u + FD_U, t0, T, n_sub, p, dist, use_dist, off, tmp)
    for i in range(NX):
        B[i] = (tmp[i] - xn[i]) / FD_U
    if E.shape[0] > 0:
        op = off.copy()
        for j in range(ND):
            hj = FD_D[j]
            op[j] = off[j] + hj
            model_step(x, u, t0, T, n_sub, p, dist, use_dist, op, tmp)
            op[j] = off[j]
            for i in range(NX):
                E[i, j] = (tmp[i] - xn[i]) / hj


# ----------------------------------------------------------------------------- estimator
@njit
def kf_init(meas, z, cov, sig):
    """z from the measurement (valve at 0 V, no disturbance), cov: scaled variances."""
    z[:] = 0.0
    z[0], z[1], z[2], z[3] = meas[M_Y], meas[M_V], meas[M_P1], meas[M_P2]
    cov[:, :] = 0.0
    cov[0, 0] = (sig[0] / Z_SCALE[0]) ** 2
    cov[1, 1] = (sig[1] / Z_SCALE[1]) ** 2
    cov[2, 2] = cov[3, 3] = (sig[2] / Z_SCALE[2]) ** 2
    cov[4, 4] = 1e-6
    cov[5, 5] = (200.0 / Z_SCALE[5]) ** 2     # up to ~200 N of friction and load at the start
    cov[6, 6] = cov[7, 7] = (1e-5 / Z_SCALE[6]) ** 2


@njit
def kf_step(meas, z, cov, u, t_prev, dt, p, dist, use_dist, sig, wq, n_sub):
    """One EKF period: predict z from t_prev over dt under the applied command u, correct with
    meas[y, v, P1, P2]. cov is in the Z_SCALE units."""
    A = np.empty((NX, NX))
    B = np.empty(NX)
    E = np.empty((NX, ND))
    xn = np.empty(NX)
    model_jacobian(z[:NX].copy(), u, t_prev, dt, n_sub, p, dist, use_dist, z[NX:].copy(), xn, A, B, E)
    # Phi in scaled units: Phi_s[i, j] = Phi[i, j] s_j / s_i
    phi = np.zeros((NZ, NZ))
    for i in range(NX):
        for j in range(NX):
            phi[i, j] = A[i, j] * Z_SCALE[j] / Z_SCALE[i]
        for j in range(ND):
            phi[i, NX + j] = E[i, j] * Z_SCALE[NX + j] / Z_SCALE[i]
    for j in range(ND):
        phi[NX + j, NX + j] = 1.0
    z[:NX] = xn
    if p[P_VALVE_HZ] <= 0.0:  # ideal valve: uv is the command
        z[4] = u
    cp = phi @ (cov @ np.ascontiguousarray(phi.T))
    for i in range(NZ):
        cp[i, i] += (wq[i] / Z_SCALE[i]) ** 2
    # correction with H = [I4 0]
    s = cp[:4, :4].copy()
    s[0, 0] += (sig[0] / Z_SCALE[0]) ** 2
    s[1, 1] += (sig[1] / Z_SCALE[1]) ** 2
    s[2, 2] += (sig[2] / Z_SCALE[2]) ** 2
    s[3, 3] += (sig[2] / Z_SCALE[3]) ** 2
    innov = np.empty(4)
    innov[0] = (meas[M_Y] - z[0]) / Z_SCALE[0]
    innov[1] = (meas[M_V] - z[1]) / Z_SCALE[1]
    innov[2] = (meas[M_P1] - z[2]) / Z_SCALE[2]
    innov[3] = (meas[M_P2] - z[3]) / Z_SCALE[3]
    k = np.ascontiguousarray(cp[:, :4]) @ np.linalg.inv(s)
    dz = k @ innov
    for i in range(NZ):
        z[i] += dz[i] * Z_SCALE[i]
    new = cp - k @ np.ascontiguousarray(cp[:4, :])
    cov[:, :] = 0.5 * (new + new.T)


# ----------------------------------------------------------------------------- QP
@njit
def _cholesky_solve(L, b):
    n = L.shape[0]
    y = np.empty(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


@njit
def dual_cd(H, f, G, lo, hi, rho, scale, nu, max_sweeps, tol):
    """min 1/2 u'Hu + f'u + sum_i rho_i dist(G_i u, [lo_i, hi_i]) (rho_i = inf: a hard row) by
    coordinate descent on its dual, warm-started from the multipliers nu (updated in place).
    Returns (u, sweeps, converged); tol: the largest change of a row's value over its scale."""
    n, m = H.shape[0], G.shape[0]
    L = np.linalg.cholesky(H)
    u0 = -_cholesky_solve(L, f)
    W = np.empty((n, m))  # H^-1 G'
    for i in range(m):
        W[:, i] = _cholesky_solve(L, G[i].copy())
    P = G @ W
    u = u0 - W @ nu
    g = G @ u
    sweeps = 0
    converged = False
    while sweeps < max_sweeps:
        sweeps += 1
        worst = 0.0
        for i in range(m):
            pii = P[i, i]
            if pii <= 0.0:
                continue
            g0 = g[i] + pii * nu[i]
            new = 0.0
            if g0 > hi[i]:
                new = (g0 - hi[i]) / pii
            elif g0 < lo[i]:
                new = (g0 - lo[i]) / pii
            new = min(max(new, -rho[i]), rho[i])
            d = new - nu[i]
            if d != 0.0:
                for j in range(m):
                    g[j] -= P[j, i] * d
                nu[i] = new
                worst = max(worst, abs(pii * d) / scale[i])
        if worst < tol:
            converged = True
            break
    return u0 - W @ nu, sweeps, converged


@njit
def mpc_solve(z, u_last, meas, k, p, dist, use_dist, useq, nu):
    """One real-time iteration from the estimate z (see the module docstring). useq (N): the
    previous solution, replaced by the new one; nu (2N): the QP's multipliers. Returns
    (u0, sweeps, status)."""
    n = int(k[K_N])
    T = k[K_T]
    n_sub = int(k[K_NSUB])
    umax = k[K_UMAX]
    t0 = meas[M_T]
    a = min(k[K_DT] / T, 1.0)  # the previous solution, shifted by one control period
    ubar = np.empty(n)
    for j in range(n):
        nxt = useq[j + 1] if j + 1 < n else useq[n - 1]
        ubar[j] = (1.0 - a) * useq[j] + a * nxt
    # simulate and linearise along ubar
    xs = np.empty((n + 1, NX))
    As = np.empty((n, NX, NX))
    Bs = np.empty((n, NX))
    E = np.empty((0, ND))
    off = z[NX:].copy()
    xs[0] = z[:NX]
    for j in range(n):
        model_jacobian(xs[j].copy(), ubar[j], t0 + j * T, T, n_sub, p, dist, use_dist, off, xs[j + 1],
                       As[j], Bs[j], E)
    # sensitivities of y and v at node k+1 to u_j
    Sy = np.zeros((n, n))
    Sv = np.zeros((n, n))
    vec = np.empty(NX)
    for j in range(n):
        vec[:] = Bs[j]
        Sy[j, j], Sv[j, j] = vec[0], vec[1]
        for kk in range(j + 1, n):
            vec = As[kk] @ vec
            Sy[kk, j], Sv[kk, j] = vec[0], vec[1]
    cy = np.empty(n)
    cv = np.empty(n)
    r = np.empty(n)
    dr = np.empty(n)
    lo_y = np.empty(n)
    hi_y = np.empty(n)
    margin = k[K_MARGIN]
    for kk in range(n):
        tau = (kk + 1) * T
        r[kk] = meas[M_YD] + meas[M_DYD] * tau + 0.5 * meas[M_DDYD] * tau * tau
        dr[kk] = meas[M_DYD] + meas[M_DDYD] * tau
        s_y = 0.0
        s_v = 0.0
        for j in range(kk + 1):
            s_y += Sy[kk, j] * ubar[j]
            s_v += Sv[kk, j] * ubar[j]
        cy[kk] = xs[kk + 1, 0] - s_y
        cv[kk] = xs[kk + 1, 1] - s_v
        lo_y[kk] = -(meas[M_F1] + meas[M_DF1] * tau) + margin - cy[kk]
        hi_y[kk] = (meas[M_F2] + meas[M_DF2] * tau) - margin - cy[kk]
    wy = np.full(n, k[K_WY])
    wv = np.full(n, k[K_WV])
    wy[n - 1] *= k[K_TERM]
    wv[n - 1] *= k[K_TERM]
    H = np.zeros((n, n))
    f = np.zeros(n)
    for kk in range(n):
        for i in range(kk + 1):
            f[i] += wy[kk] * Sy[kk, i] * (cy[kk] - r[kk]) + wv[kk] * Sv[kk, i] * (cv[kk] - dr[kk])
            for j in range(kk + 1):
                H[i, j] += wy[kk] * Sy[kk, i] * Sy[kk, j] + wv[kk] * Sv[kk, i] * Sv[kk, j]
    wd = k[K_WD]
    for i in range(n):
        H[i, i] += k[K_WU] + (2.0 * wd if i < n - 1 else wd)
        if i > 0:
            H[i, i - 1] -= wd
            H[i - 1, i] -= wd
    f[0] -= wd * u_last
    # a tiny ridge keeps H positive definite when the weights leave a direction free
    ridge = 1e-12 * (np.trace(H) / n + 1e-300)
    for i in range(n):
        H[i, i] += ridge
    G = np.zeros((2 * n, n))
    lo = np.empty(2 * n)
    hi = np.empty(2 * n)
    rho = np.empty(2 * n)
    scale = np.empty(2 * n)
    for i in range(n):
        G[i, i] = 1.0
        lo[i], hi[i], rho[i], scale[i] = -umax, umax, np.inf, umax
        G[n + i] = Sy[i]
        lo[n + i], hi[n + i], rho[n + i], scale[n + i] = lo_y[i], hi_y[i], k[K_RHO], k[K_YS]
    u, sweeps, converged = dual_cd(H, f, G, lo, hi, rho, scale, nu, int(k[K_SWEEPS]), k[K_TOL])
    for i in range(n):
        if not math.isfinite(u[i]):
            nu[:] = 0.0
            return math.nan, sweeps, ST_NONFINITE
    for i in range(n):
        useq[i] = min(max(u[i], -umax), umax)
    return useq[0], sweeps, ST_OK if converged else ST_MAX_ITER


@njit
def window_error(snap, wu, t0, dt, n_sub, p, dist, use_dist, meas, sig):
    """The squared error, over the sensor noise, of the model p's open-loop prediction of
    meas[y, v, P1, P2] from the estimate ``snap`` taken at t0, under the commands wu applied since
    (one per period dt); the disturbance estimates are held."""
    x = snap[:NX].copy()
    off = snap[NX:].copy()
    out = np.empty(NX)
    for j in range(wu.shape[0]):
        model_step(x, wu[j], t0 + j * dt, dt, n_sub, p, dist, use_dist, off, out)
        x[:] = out
        if p[P_VALVE_HZ] <= 0.0:
            x[4] = wu[j]
    return (((meas[M_Y] - x[0]) / sig[0]) ** 2 + ((meas[M_V] - x[1]) / sig[1]) ** 2
            + ((meas[M_P1] - x[2]) / sig[2]) ** 2 + ((meas[M_P2] - x[3]) / sig[2]) ** 2)


@njit
def bank_period(meas, zs, covs, snaps, wu, wt, scores, chosen, first, u_last, dt, k, models, dist,
                use_dist, sig, wq, useq, nu, forget, log_ratio):
    """The model bank's period. Every member's EKF (models[i], its own zs[i], covs[i]) steps on the
    same measurement and command. Over windows of len(wu) periods each member also predicts the
    measurement open loop from its estimate at the window's start (snaps[i], taken at wt[0]; wt[1]
    counts the commands recorded in wu): its score is the exponentially forgotten mean (weight
    ``forget`` on the past) of the log of that prediction's squared error (:func:`window_error`).
    A window's prediction spans tens of milliseconds, the band the MPC's horizon acts in; a one-step
    innovation favours slow valve models on fast valves (docs/mpc.md). The QP runs on the member
    ``chosen``, which moves to the best-scoring one when that one's score is lower by more than
    ``log_ratio``. Returns (u, sweeps, status, chosen). A member whose estimate diverges restarts
    from the measurement, scored as the worst member; the chosen one's divergence is ST_NONFINITE."""
    n_sub_kf = max(1, int(math.ceil(dt / (k[K_T] / k[K_NSUB]) - 1e-9)))
    m = zs.shape[0]
    if first:
        for i in range(m):
            kf_init(meas, zs[i], covs[i], sig)
        scores[:] = 0.0
        wt[1] = 0.0
    else:
        wu[int(wt[1])] = u_last
        wt[1] += 1.0
        for i in range(m):
            if all_finite(zs[i]) and all_finite(covs[i]):  # a diverged member is restarted below
                kf_step(meas, zs[i], covs[i], u_last, meas[M_T] - dt, dt, models[i], dist, use_dist, sig,
                        wq, n_sub_kf)
        if int(wt[1]) == wu.shape[0]:
            for i in range(m):
                err = window_error(snaps[i], wu, wt[0], dt, n_sub_kf, models[i], dist, use_dist, meas, sig)
                scores[i] = forget * scores[i] + (1.0 - forget) * math.log(err + 1e-12)
            wt[1] = 0.0
    healthy = np.empty(m, dtype=np.bool_)
    worst = -math.inf
    for i in range(m):
        healthy[i] = math.isfinite(scores[i]) and all_finite(zs[i]) and all_finite(covs[i])
        if healthy[i]:
            worst = max(worst, scores[i])
    for i in range(m):
        if i != chosen and not healthy[i]:
            kf_init(meas, zs[i], covs[i], sig)
            scores[i] = worst if math.isfinite(worst) else 0.0
    if wt[1] == 0.0:  # a window starts: every member's corrected estimate is its next prediction's start
        snaps[:, :] = zs
        wt[0] = meas[M_T]
    best = chosen
    for i in range(m):
        if scores[i] < scores[best]:
            best = i
    if scores[best] < scores[chosen] - log_ratio:
        chosen = best
    if not (all_finite(zs[chosen]) and all_finite(covs[chosen])):
        return math.nan, 0, ST_NONFINITE, chosen
    u, sweeps, status = mpc_solve(zs[chosen], u_last, meas, k, models[chosen], dist, use_dist, useq, nu)
    return u, sweeps, status, chosen


@njit
def mpc_period(meas, z, cov, first, u_last, dt, k, p, dist, use_dist, sig, wq, useq, nu):
    """The estimator, then the real-time iteration: (u, sweeps, status)."""
    n_sub_kf = max(1, int(math.ceil(dt / (k[K_T] / k[K_NSUB]) - 1e-9)))
    if first:
        kf_init(meas, z, cov, sig)
    else:
        kf_step(meas, z, cov, u_last, meas[M_T] - dt, dt, p, dist, use_dist, sig, wq, n_sub_kf)
    for i in range(NZ):
        if not math.isfinite(z[i]):
            return math.nan, 0, ST_NONFINITE
    return mpc_solve(z, u_last, meas, k, p, dist, use_dist, useq, nu)


# ----------------------------------------------------------------------------- the controller
def _percentiles(ns: list[int], key: str) -> dict[str, float]:
    names = [f"{key}_median", f"{key}_p95", f"{key}_p99", f"{key}_max"]
    if not ns:
        return dict.fromkeys(names, math.nan)
    ms = np.asarray(ns, dtype=float) * 1e-6
    return dict(zip(names, [*(float(q) for q in np.percentile(ms, [50, 95, 99])), float(ms.max())]))


class MPCController:
    """The MPC as a controller object with the scripted controllers' interface: ``reset()``, then
    ``controller(meas) -> u`` once per control period. ``state`` holds the estimate and the last
    QP's figures (layout S_*); ``stats()`` the episode's solve times, sweeps and fallbacks.

    ``bank`` (one row of model parameters per member of ``cfg.valve_bank_hz``, in its order) makes it
    the multiple-model MPC (:func:`bank_period`); ``bank_members`` then counts the periods each
    member drove the QP.

    A non-finite measurement channel (a sensor dropout) is replaced by its last finite value, counted
    in ``held_periods``; with no finite value yet the command is 0 V and every state is held, as for
    the compiled model-based laws (agents.controller.controller_step)."""

    def __init__(self, name: str, kind: int, cfg: MPCParams, model: np.ndarray, dist: np.ndarray,
                 use_dist: bool, dt: float, nominal: np.ndarray, fallback: Any,
                 oracle: bool = False, bank: np.ndarray | None = None) -> None:
        self.name, self.kind, self.config = name, kind, cfg
        self.oracle = oracle
        self.model = np.ascontiguousarray(model, dtype=np.float64)
        self.nominal = np.ascontiguousarray(nominal, dtype=np.float64)
        self.dist = np.ascontiguousarray(dist, dtype=np.float64)
        self.use_dist = bool(use_dist)
        self.dt = float(dt)
        self.params = np.append(cfg.to_array(), self.dt)
        self.sig = np.array([cfg.sigma_y, cfg.sigma_v, cfg.sigma_p])
        self.wq = np.array([cfg.w_y, cfg.w_v, cfg.w_p, cfg.w_p, cfg.w_valve, cfg.w_force, cfg.w_flow,
                            cfg.w_flow])
        self.fallback = fallback
        self.state = np.zeros(N_MPC_STATE)
        self.cov = np.zeros((NZ, NZ))
        self.useq = np.zeros(cfg.horizon)
        self.nu = np.zeros(2 * cfg.horizon)
        self.bank = None if bank is None else np.ascontiguousarray(bank, dtype=np.float64)
        if self.bank is not None:
            if self.bank.shape != (len(cfg.valve_bank_hz), self.model.shape[0]):
                raise ValueError(f"bank of shape {self.bank.shape}: one row of {self.model.shape[0]} model "
                                 f"parameters per member of valve_bank_hz = {cfg.valve_bank_hz} needed")
            m = self.bank.shape[0]
            self.zs, self.covs, self.snaps = np.zeros((m, NZ)), np.zeros((m, NZ, NZ)), np.zeros((m, NZ))
            self.scores, self.window_t = np.zeros(m), np.zeros(2)
            n_window = max(1, round(cfg.bank_window_s / dt))
            self.window_u = np.zeros(n_window)
            self.forget = math.exp(-n_window * dt / cfg.bank_memory_s)
            self.log_ratio = -math.log(cfg.bank_switch_ratio)
        # replaced in tests to make the solver fail
        self.solver = mpc_period if self.bank is None else self._bank_solver
        self.reset()

    def reset(self) -> None:
        self.state[:] = 0.0
        self.cov[:, :] = 0.0
        self.useq[:] = 0.0
        self.nu[:] = 0.0
        self.held = np.full(N_MEAS, np.nan)
        self.held_periods = 0
        self._first = True
        self.fallback.reset()
        self.solve_ns: list[int] = []      # wall time of each period's solve [ns]
        self.solve_cpu_ns: list[int] = []  # its thread CPU time: without the waits of a loaded machine
        self.sweeps: list[int] = []
        self.fallbacks = 0
        self.not_converged = 0
        self.state[S_VALVE] = self.model[P_VALVE_HZ]  # the oracle's is the condition's valve
        if self.bank is not None:
            for a in (self.zs, self.covs, self.snaps, self.scores, self.window_t, self.window_u):
                a[...] = 0.0
            self.chosen = self.config.valve_bank_hz.index(self.config.valve_bandwidth_hz)
            self.bank_members = np.zeros(self.bank.shape[0], dtype=np.int64)

    def _bank_solver(self, meas, z, cov, first, u_last, dt, k, p, dist, use_dist, sig, wq, useq, nu):
        """mpc_period's seam for the bank: z and cov become the chosen member's."""
        u, sweeps, status, self.chosen = bank_period(
            meas, self.zs, self.covs, self.snaps, self.window_u, self.window_t, self.scores, self.chosen,
            first, u_last, dt, k, self.bank, dist, use_dist, sig, wq, useq, nu, self.forget, self.log_ratio)
        z[:], cov[:, :] = self.zs[self.chosen], self.covs[self.chosen]
        self.bank_members[self.chosen] += 1
        self.state[S_VALVE] = self.config.valve_bank_hz[self.chosen]
        return u, sweeps, status

    def _snapshot(self) -> tuple[np.ndarray, ...]:
        z = self.state[S_Z:S_Z + NZ]
        bank = () if self.bank is None else tuple(a.copy() for a in self._bank_arrays())
        return (z.copy(), self.cov.copy(), self.useq.copy(), self.nu.copy(), *bank)

    def _restore(self, saved: tuple[np.ndarray, ...]) -> None:
        z = self.state[S_Z:S_Z + NZ]
        z[:], self.cov[:, :], self.useq[:], self.nu[:] = saved[:4]
        for a, b in zip(self._bank_arrays(), saved[4:]):
            a[...] = b

    def _bank_arrays(self) -> tuple[np.ndarray, ...]:
        if self.bank is None:
            return ()
        return (self.zs, self.covs, self.snaps, self.scores, self.window_t, self.window_u)

    def __call__(self, meas: np.ndarray) -> float:
        u_fb = self.fallback(meas)
        if measurement_finite(meas):
            self.held[:] = meas
        else:
            ok = np.isfinite(meas)
            self.held[ok] = meas[ok]
            if not np.isfinite(self.held).all():
                return 0.0
            self.held_periods += 1
            meas = self.held.copy()
        z = self.state[S_Z:S_Z + NZ]
        saved = self._snapshot()
        t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        u, sweeps, status = self.solver(meas, z, self.cov, self._first, self.state[S_ULAST], self.dt,
                                        self.params, self.model, self.dist, self.use_dist, self.sig,
                                        self.wq, self.useq, self.nu)
        self.solve_cpu_ns.append(time.thread_time_ns() - c0)
        self.solve_ns.append(time.perf_counter_ns() - t0)
        self.sweeps.append(int(sweeps))
        umax = self.config.u_limit
        if status == ST_NONFINITE or not math.isfinite(u):
            self.fallbacks += 1
            u = min(max(float(u_fb), -umax), umax) if math.isfinite(u_fb) else 0.0
            if not np.all(np.isfinite(z)):  # a diverged estimate restarts from the next measurement
                self._restore(saved)
                self._first = True
            else:
                self.useq[:] = u
                self.nu[:] = 0.0
                self._first = False
        else:
            self._first = False
            if status == ST_MAX_ITER:
                self.not_converged += 1
            u = min(max(float(u), -umax), umax)
        self.state[S_ULAST] = u
        self.state[S_SWEEPS] = sweeps
        self.state[S_STATUS] = status
        return u

    def applied(self, u: float) -> None:
        """The command [V] the plant received this period when another part changed this MPC's (a
        residual on its command, agents.residual): the estimator predicts the next period with it,
        saturated at u_limit as the MPC's own command is."""
        umax = self.config.u_limit
        self.state[S_ULAST] = min(max(float(u), -umax), umax)

    def stats(self) -> dict[str, float]:
        """The episode so far: periods, solve time percentiles [ms] (the estimator, the linearisation
        and the QP, with the Python call; wall ``solve_ms_*`` and thread CPU ``solve_cpu_ms_*``),
        sweeps (mean, max), fallbacks and unconverged QPs (sweep budget spent)."""
        sw = np.asarray(self.sweeps, dtype=float)
        return {"periods": len(self.solve_ns), **_percentiles(self.solve_ns, "solve_ms"),
                **_percentiles(self.solve_cpu_ns, "solve_cpu_ms"),
                "sweeps_mean": float(sw.mean()) if sw.size else math.nan,
                "sweeps_max": float(sw.max()) if sw.size else math.nan,
                "fallbacks": self.fallbacks, "not_converged": self.not_converged,
                **({} if self.bank is None else {
                    f"bank_share_{f:g}hz": float(c) / max(1, len(self.solve_ns))
                    for f, c in zip(self.config.valve_bank_hz, self.bank_members)})}

    def __repr__(self) -> str:
        return f"MPCController({self.name!r})"


def mpc_params(**kw: Any) -> MPCParams:
    return MPCParams(**kw)


# the bank of MPC-adaptive: log-spaced from the families' slowest valve (20 Hz) to 120 Hz, the fastest
# that the 2 ms RK4 step integrates accurately; an ideal-valve member is left out: it chattered at the
# saturation after a far start and left the bounds there (docs/mpc.md)
ADAPTIVE_BANK_HZ = (120.0, 60.0, 40.0, 30.0, 20.0)


def adaptive_params(**kw: Any) -> MPCParams:
    """MPC-adaptive: the MPC with a bank of valve models (ADAPTIVE_BANK_HZ), starting on 60 Hz."""
    return MPCParams(**{"valve_bank_hz": ADAPTIVE_BANK_HZ, **kw})


def oracle_params(**kw: Any) -> MPCParams:
    """The oracle's model is stiff (friction's tanh, the valve lag): 0.5 ms RK4 steps. r_du = 1e-4:
    the MPC's 1e-3 damps the chatter of its valve model's error, which the oracle does not have; at
    1e-3 the oracle left the bounds on envelope-ood-v0/example3-ood/012 (docs/mpc.md)."""
    return MPCParams(**{"substep": 5e-4, "r_du": 1e-4, **kw})
