"""C1: command-filtered adaptive prescribed-time control (paper section 3.3), and its ablations.

C3, C4 and C5 are configurations of this one controller (:func:`c3_params` etc.):
C3 = C1 with p = 1; C4 = C3 without the smooth robust (chi) terms; C5 = C4 without the auxiliary
(filter-error compensating) system. C1-AW (:func:`c1_aw_params`, beyond the paper) is C1 aware of the
valve's saturation and of the 1 ms hold, with the same laws (C1Params lists its options;
docs/c1-envelope.md the measurements). Laws, with g1 = g2 = 1 (section 3.3; the example listing's
alpha1 with a "mu1 chi1" term and no mu2 contradicts it and is not used):

    z1 = zeta - alpha0, z2 = x2 - a2f, z3 = x3 - a3f, v_i = z_i - iota_i, s_i = p v_i
    alpha1 = (-k1 s1 + dalpha0 - kap1 p iota1 - mu1 nu1 - mu2) / mu1
    alpha2 = -k2 s2 + da2f - mu1 v1 - mu1 iota1 - chi2 - kap2 p iota2 - nu2
    u      = (-k3 s3 + da3f + xi3 - v2 - iota2 - chi3 - kap3 p iota3) / g3
    da_jf  = -w_j p^k eps_j,  eps_j = a_jf - alpha_{j-1}
    diota1 = -kap1 p iota1 + mu1 (iota2 + eps2) - mu1 nu1
    diota2 = -kap2 p iota2 + (iota3 + eps3) - mu1 iota1 - nu2
    diota3 = -kap3 p iota3 - iota2
    nu1 = iota1 N1^2 / (iota1 N1 tanh(iota1 mu1 / w1) + w1 / mu1)
    nu2 = iota2 N2^2 / (iota2 N2 tanh(iota2 / w2) + w2)
    dN1 = g11 p^2 mu1 |iota1| - s11 p N1,  dN2 = g21 p^2 |iota2| - s21 p N2
    varpi_j = s_j |f_j|^2 / (s_j |f_j| tanh(s_j / l) + l),  f2 = [x2, 1], f3 = [x3, 1]
    chi_j = s_j varpi_j^2 M_j^2 / (s_j varpi_j M_j tanh(s_j varpi_j / l) + l)
    dM_j = gam_j p varpi_j s_j - sig_j p M_j,  w_i(t) = 80 / (1 + t), l(t) = 50 / (1 + t)

Then dv1 = mu1 v2 - k1 s1, dv2 = v3 - k2 s2 - mu1 v1 - chi2 + (uncertainty) and dv3 = -k3 s3 - v2 -
chi3 + (uncertainty): the cross terms cancel in the Lyapunov derivative (tests/test_c1.py checks it
numerically).

Choices the paper leaves open, documented in the README:
- kap1 = kap2 = kap3 = 5 (not given in the paper).
- Filter exponent k = 1 (section 3.3; the example listing has k = 2, selectable). With k = 2 the
  filters' 3000 rad/s pole after tP passes Example 3's measurement noise into da3f and C1's command
  sits at the +-10 V saturation 90 % of the time (mean |u| 9.1 V against 0.27 V with k = 1).
- Filters start at their inputs (a2f(0) = alpha1(0), a3f(0) = alpha2(0)), estimates at 0.
- States advance by the exact solution over each 1 ms period (agents/integrators.py).
- g3 is evaluated with pressure drops floored at ``min_drop`` (1e-3 (Ps - Pr)) so u stays finite
  when a chamber reaches Pr or Ps, and |u| is limited to ``u_limit`` (1000 V, far above anything
  physical: the environment's +-u_max saturation is the real limit).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from agents.barrier_transform import clamp_inside, zeta_mu
from agents.integrators import exp_step, filter_step
from agents.prescribed_time import prescribed_time
from hydro_env.jit import njit
from hydro_env.measurement import M_DF1, M_DF2, M_DYD, M_F1, M_F2, M_P1, M_P2, M_T, M_V, M_Y, M_YD
from hydro_env.normal_form import g3_of, x3_of, xi3_of
from hydro_env.params import P_PR, P_PS
from hydro_env.validation import check_fields, check_nonnegative, check_positive, check_range

# state layout: integrated states, then diagnostics written at every call
(S_INIT, S_A2F, S_A3F, S_I1, S_I2, S_I3, S_N1, S_N2, S_M2, S_M3,
 S_EPS2, S_EPS3, S_Z1, S_Z2, S_Z3, S_ALPHA1, S_ALPHA2, S_P, S_CHI2, S_CHI3, S_NUM, S_DU, S_CLOCK) = range(23)
N_C1_STATE = 23


@dataclass(frozen=True)
class C1Params:
    """Gains of C1 (paper Example 1 values as defaults). Times in s, rates in 1/s, voltages in V.

    The fields after ``u_limit`` are off by default (the paper's C1) and make up C1-AW
    (:func:`c1_aw_params`), the saturation- and sampling-aware extension:

    - ``u_sat`` > 0: the controller knows the valve's saturation +-u_sat [V]. It returns sat(u), and
      the auxiliary system takes the part of the command the valve cannot deliver,
      ``diota3 = -kap3 p iota3 - iota2 + g3 (sat(u) - u)``, as in command-filtered backstepping with
      input saturation: v3 = z3 - iota3 then excludes what saturation caused, so the adaptive laws do
      not integrate it. 0 = unaware (the paper).
    - ``freeze_saturated``: while |u| > u_sat the estimates N1, N2, M2, M3 only leak (conditional
      integration).
    - ``estimate_cap``: projection of N1, N2, M2, M3 onto [0, estimate_cap] (inf = none).
    - ``w_floor``, ``l_floor``: lower bounds of w_i(t) = w_num / (1 + t) and l(t) = l_num / (1 + t);
      the paper's schedules shrink towards 0, which turns the smooth robust terms into sign functions
      that a 1 ms hold cannot follow. 0 = the paper's.
    - ``implicit_nu``: discretisation of the auxiliary system. nu_i = iota_i G_i with G_i >= 0, so the
      exact step over dt can take G_i into the pole (``-(kap_i p + G_i) iota_i``) instead of holding
      nu_i as an input; held, the loop nu ~ N sign(iota), dN ~ |iota| grows without bound at 1 ms.
    - ``robust_hold_gain`` c: the smooth robust terms are limited to |chi_j| <= c |v_j| / dt, so that
      over one held period they move v_j by at most the fraction c of itself (inf = the paper's).
    - ``velocity_limit`` [m/s], ``acceleration_limit`` [m/s^2]: magnitude limits of the command
      filters' inputs alpha1, alpha2 (command-filtered backstepping with magnitude-limited filters,
      Farrell et al. 2009): eps = a_f - alpha then carries the limited part into the auxiliary system.
    - ``saturated_clock_rate``: the prescribed-time schedule runs on a clock tau that advances at this
      rate (0..1) while the command is saturated, so p(tau) waits for the valve from a far start.
    - ``filters_start_at_input``: a2f(0) = alpha1(0), a3f(0) = alpha2(0) (True, our default reading)
      or a2f(0) = a3f(0) = 0.
    """

    t_p: float = 1.0
    eta: float = 1.0
    bf: float = 0.1
    k1: float = 5.0
    k2: float = 25.0
    k3: float = 30.0
    kap1: float = 5.0
    kap2: float = 5.0
    kap3: float = 5.0
    gam2: float = 50.0
    gam3: float = 200.0
    sig2: float = 0.005
    sig3: float = 0.05
    g11: float = 30.0
    g21: float = 30.0
    s11: float = 1.0
    s21: float = 1.0
    w2: float = 30.0
    w3: float = 20.0
    filter_exponent: float = 1.0
    w_num: float = 80.0
    l_num: float = 50.0
    prescribed_time: bool = True
    robust: bool = True
    auxiliary: bool = True
    min_drop_fraction: float = 1e-3
    u_limit: float = 1000.0
    u_sat: float = 0.0
    freeze_saturated: bool = False
    estimate_cap: float = math.inf
    w_floor: float = 0.0
    l_floor: float = 0.0
    implicit_nu: bool = False
    filters_start_at_input: bool = True
    robust_hold_gain: float = math.inf
    velocity_limit: float = math.inf
    acceleration_limit: float = math.inf
    saturated_clock_rate: float = 1.0
    saturation_aux_gain: float = 1.0
    name: str = "C1"

    def __post_init__(self) -> None:
        check_fields(self)  # every field's type (bools are flags, not numbers); ranges below
        for f in ("t_p", "eta", "bf", "k1", "k2", "k3", "w2", "w3", "w_num", "l_num", "u_limit"):
            object.__setattr__(self, f, check_positive(f, getattr(self, f)))
        for f in ("kap1", "kap2", "kap3", "gam2", "gam3", "sig2", "sig3", "g11", "g21", "s11", "s21",
                  "u_sat", "w_floor", "l_floor"):
            object.__setattr__(self, f, check_nonnegative(f, getattr(self, f)))
        check_range("filter_exponent", self.filter_exponent, 0.0, 4.0)
        check_range("min_drop_fraction", self.min_drop_fraction, 1e-9, 0.5)
        check_range("estimate_cap", self.estimate_cap, 0.0, math.inf, low_open=True)
        check_range("robust_hold_gain", self.robust_hold_gain, 0.0, math.inf, low_open=True)
        check_range("velocity_limit", self.velocity_limit, 0.0, math.inf, low_open=True)
        check_range("acceleration_limit", self.acceleration_limit, 0.0, math.inf, low_open=True)
        check_range("saturated_clock_rate", self.saturated_clock_rate, 0.0, 1.0)
        check_range("saturation_aux_gain", self.saturation_aux_gain, 0.0, 1.0)
        if self.freeze_saturated and self.u_sat == 0.0:
            raise ValueError("freeze_saturated = True needs the saturation: u_sat = 0.0 is outside the "
                             "allowed range (0, inf) for it")

    def replace(self, **kw: object) -> C1Params:
        return dataclasses.replace(self, **kw)

    def to_array(self) -> np.ndarray:
        """The packed kernel parameters, slot K_<FIELD> for each field of PARAM_FIELDS."""
        return np.array([float(getattr(self, f)) for f in PARAM_FIELDS], dtype=np.float64)


# Packed parameter layout, derived from the dataclass: slot i holds field PARAM_FIELDS[i] (as float).
PARAM_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(C1Params) if f.name != "name")
_SLOT = {f: i for i, f in enumerate(PARAM_FIELDS)}
K_TP, K_ETA, K_BF = _SLOT["t_p"], _SLOT["eta"], _SLOT["bf"]
K_K1, K_K2, K_K3 = _SLOT["k1"], _SLOT["k2"], _SLOT["k3"]
K_KAP1, K_KAP2, K_KAP3 = _SLOT["kap1"], _SLOT["kap2"], _SLOT["kap3"]
K_GAM2, K_GAM3, K_SIG2, K_SIG3 = _SLOT["gam2"], _SLOT["gam3"], _SLOT["sig2"], _SLOT["sig3"]
K_G11, K_G21, K_S11, K_S21 = _SLOT["g11"], _SLOT["g21"], _SLOT["s11"], _SLOT["s21"]
K_W2, K_W3, K_FEXP = _SLOT["w2"], _SLOT["w3"], _SLOT["filter_exponent"]
K_WNUM, K_LNUM = _SLOT["w_num"], _SLOT["l_num"]
K_USE_PT, K_USE_ROBUST, K_USE_AUX = _SLOT["prescribed_time"], _SLOT["robust"], _SLOT["auxiliary"]
K_MINDROP, K_ULIM = _SLOT["min_drop_fraction"], _SLOT["u_limit"]
K_USAT, K_FREEZE, K_CAP = _SLOT["u_sat"], _SLOT["freeze_saturated"], _SLOT["estimate_cap"]
K_WFLOOR, K_LFLOOR, K_IMPLICIT_NU = _SLOT["w_floor"], _SLOT["l_floor"], _SLOT["implicit_nu"]
K_FILTER_AT_INPUT, K_HOLD_GAIN = _SLOT["filters_start_at_input"], _SLOT["robust_hold_gain"]
K_VLIM, K_ALIM = _SLOT["velocity_limit"], _SLOT["acceleration_limit"]
K_CLOCK_RATE, K_AUX_GAIN = _SLOT["saturated_clock_rate"], _SLOT["saturation_aux_gain"]
N_C1_PARAMS = len(PARAM_FIELDS)


def c1_params(**kw: object) -> C1Params:
    return C1Params(**kw)


def c3_params(**kw: object) -> C1Params:
    """C3: C1 without the prescribed-time function (p = 1)."""
    return C1Params(prescribed_time=False, name="C3").replace(**kw)


def c4_params(**kw: object) -> C1Params:
    """C4: C3 without the smooth robust terms (chi = 0, M frozen; the paper's gam = sig = 0)."""
    return C1Params(prescribed_time=False, robust=False, name="C4").replace(**kw)


def c5_params(**kw: object) -> C1Params:
    """C5: C4 without the auxiliary system (iota = nu = 0, kap = 0)."""
    return C1Params(prescribed_time=False, robust=False, auxiliary=False, name="C5").replace(**kw)


def c1_aw_params(u_sat: float = 10.0, **kw: object) -> C1Params:
    """C1-AW: C1 aware of the valve's saturation +-u_sat [V] and of the sampling (beyond the paper).

    Each setting is a C1Params field; the values were chosen by the measurements of
    ``python -m experiments.studies.basin`` (docs/c1-envelope.md gives the basin with each one removed).
    """
    base = C1Params(u_sat=u_sat, freeze_saturated=True, estimate_cap=AW_ESTIMATE_CAP,
                    w_floor=AW_W_FLOOR, l_floor=AW_L_FLOOR, implicit_nu=True, g11=AW_N_GAIN,
                    g21=AW_N_GAIN, name="C1-AW")
    return base.replace(**kw)


# C1-AW's settings (docs/c1-envelope.md has the measurements behind each; the auxiliary system takes
# the whole sat(u) - u (saturation_aux_gain = 1); the other options, robust_hold_gain, the velocity
# and acceleration limits and the saturated clock, measured no better or worse and are left off)
AW_ESTIMATE_CAP = 100.0  # N1, N2, M2, M3 projected onto [0, 100]
AW_N_GAIN = 10.0  # g11 = g21 (the paper's 30): N's bursts under a valve lag at 1 ms, yet 0 loses far starts
AW_W_FLOOR = 8.0  # w_i(t) >= 8 (the paper's 80 / (1 + t) reaches it at t = 9 s)
AW_L_FLOOR = 5.0  # l(t) >= 5 (50 / (1 + t) reaches it at t = 9 s)


@njit
def _nu_gain(iota, n_hat, w):
    # nu = iota G, G = N^2 / (iota N tanh(iota / w) + w) >= 0: the auxiliary system's robust term
    return n_hat * n_hat / (iota * n_hat * math.tanh(iota / w) + w)


@njit
def _nu(iota, n_hat, w):
    # nu = iota N^2 / (iota N tanh(iota / w) + w): the robust term of the auxiliary system
    return iota * n_hat * n_hat / (iota * n_hat * math.tanh(iota / w) + w)


@njit
def _smooth(s, fnorm, m_hat, lt):
    """(varpi, chi) of the smooth robust term for error s, regressor norm |f| and estimate M."""
    varpi = s * fnorm * fnorm / (s * fnorm * math.tanh(s / lt) + lt)
    sv = s * varpi
    chi = sv * varpi * m_hat * m_hat / (sv * m_hat * math.tanh(sv / lt) + lt)
    return varpi, chi


@njit
def _hold_limited(chi, v, c, dt):
    """chi limited to c |v| / dt (c = inf: unchanged)."""
    if c == math.inf:
        return chi
    lim = c * abs(v) / dt
    return min(max(chi, -lim), lim)


@njit
def _estimate_step(x, leak, drive, dt, frozen, cap):
    """dx = drive - leak x over dt (drive dropped while frozen), projected onto [0, cap]."""
    x = exp_step(x, leak, 0.0 if frozen else drive, dt)
    return min(x, cap)


@njit
def c1_step(meas, nom, k, st, dt):
    """One control period of C1/C3/C4/C5/C1-AW: returns the voltage and advances st.

    The paper's C1 returns the unsaturated command (limited to u_limit); with u_sat > 0 it returns
    sat(u) and feeds sat(u) - u to the auxiliary system.
    """
    t = meas[M_T]
    if k[K_USE_PT] > 0.5:
        clock = t if k[K_CLOCK_RATE] == 1.0 else st[S_CLOCK]
        p, _ = prescribed_time(clock, k[K_TP], k[K_ETA], k[K_BF])
    else:
        p = 1.0
    aux = k[K_USE_AUX] > 0.5
    robust = k[K_USE_ROBUST] > 0.5
    implicit_nu = k[K_IMPLICIT_NU] > 0.5
    f1, df1, f2, df2 = meas[M_F1], meas[M_DF1], meas[M_F2], meas[M_DF2]
    y = clamp_inside(meas[M_Y], f1, f2)
    x2 = meas[M_V]
    x3 = x3_of(meas[M_P1], meas[M_P2], nom)
    zeta, mu1, mu2 = zeta_mu(y, f1, df1, f2, df2)
    yd, dyd = meas[M_YD], meas[M_DYD]
    alpha0, mu1d, mu2d = zeta_mu(yd, f1, df1, f2, df2)
    dalpha0 = mu1d * dyd + mu2d
    w_t = max(k[K_WNUM] / (1.0 + t), k[K_WFLOOR])
    l_t = max(k[K_LNUM] / (1.0 + t), k[K_LFLOOR])
    fexp = k[K_FEXP]
    pk = p if fexp == 1.0 else p ** fexp  # x ** 1.0 == x exactly: skip the pow call
    at_input = k[K_FILTER_AT_INPUT] > 0.5

    i1, i2, i3 = (st[S_I1], st[S_I2], st[S_I3]) if aux else (0.0, 0.0, 0.0)
    n1, n2 = st[S_N1], st[S_N2]
    kap1, kap2, kap3 = (k[K_KAP1], k[K_KAP2], k[K_KAP3]) if aux else (0.0, 0.0, 0.0)

    # step 1
    z1 = zeta - alpha0
    v1 = z1 - i1
    s1 = p * v1
    nu1 = _nu(i1, n1, w_t / mu1) if aux else 0.0
    alpha1 = (-k[K_K1] * s1 + dalpha0 - kap1 * p * i1 - mu1 * nu1 - mu2) / mu1
    vlim = k[K_VLIM]
    alpha1c = alpha1 if vlim == math.inf else min(max(alpha1, -vlim), vlim)
    if st[S_INIT] < 0.5 and at_input:
        st[S_A2F] = alpha1c
    a2f = st[S_A2F]
    eps2 = a2f - alpha1
    a2f_new, da2f = filter_step(a2f, alpha1c, k[K_W2] * pk, dt)

    # step 2
    z2 = x2 - a2f
    v2 = z2 - i2
    s2 = p * v2
    nu2 = _nu(i2, n2, w_t) if aux else 0.0
    if robust:
        varpi2, chi2 = _smooth(s2, math.sqrt(x2 * x2 + 1.0), st[S_M2], l_t)
        chi2 = _hold_limited(chi2, v2, k[K_HOLD_GAIN], dt)
    else:
        varpi2, chi2 = 0.0, 0.0
    alpha2 = (-k[K_K2] * s2 + da2f - mu1 * v1 - mu1 * i1 - chi2 - kap2 * p * i2 - nu2)
    alim = k[K_ALIM]
    alpha2c = alpha2 if alim == math.inf else min(max(alpha2, -alim), alim)
    if st[S_INIT] < 0.5:
        if at_input:
            st[S_A3F] = alpha2c
        st[S_INIT] = 1.0
    a3f = st[S_A3F]
    eps3 = a3f - alpha2
    a3f_new, da3f = filter_step(a3f, alpha2c, k[K_W3] * pk, dt)

    # step 3
    z3 = x3 - a3f
    v3 = z3 - i3
    s3 = p * v3
    if robust:
        varpi3, chi3 = _smooth(s3, math.sqrt(x3 * x3 + 1.0), st[S_M3], l_t)
        chi3 = _hold_limited(chi3, v3, k[K_HOLD_GAIN], dt)
    else:
        varpi3, chi3 = 0.0, 0.0
    num = -k[K_K3] * s3 + da3f + xi3_of(y, x2, nom) - v2 - i2 - chi3 - kap3 * p * i3
    min_drop = k[K_MINDROP] * (nom[P_PS] - nom[P_PR])
    g3 = g3_of(num, y, meas[M_P1], meas[M_P2], nom, min_drop)
    u = num / g3
    ulim = k[K_ULIM]
    if not math.isfinite(u):
        u = 0.0
    u = min(max(u, -ulim), ulim)
    usat = k[K_USAT]
    du = 0.0  # sat(u) - u [V]
    if usat > 0.0:
        u_out = min(max(u, -usat), usat)
        du = u_out - u
        u = u_out
    frozen = du != 0.0 and k[K_FREEZE] > 0.5
    cap = k[K_CAP]

    # advance the controller's own states over dt (exact for the held right-hand sides)
    st[S_A2F] = a2f_new
    st[S_A3F] = a3f_new
    if aux:
        if implicit_nu:
            g1n = mu1 * _nu_gain(i1, n1, w_t / mu1)
            g2n = _nu_gain(i2, n2, w_t)
            st[S_I1] = exp_step(i1, kap1 * p + g1n, mu1 * (i2 + eps2), dt)
            st[S_I2] = exp_step(i2, kap2 * p + g2n, (i3 + eps3) - mu1 * i1, dt)
        else:
            st[S_I1] = exp_step(i1, kap1 * p, mu1 * (i2 + eps2) - mu1 * nu1, dt)
            st[S_I2] = exp_step(i2, kap2 * p, (i3 + eps3) - mu1 * i1 - nu2, dt)
        st[S_I3] = exp_step(i3, kap3 * p, -i2 + k[K_AUX_GAIN] * g3 * du, dt)
        st[S_N1] = _estimate_step(n1, k[K_S11] * p, k[K_G11] * p * p * mu1 * abs(i1), dt, frozen, cap)
        st[S_N2] = _estimate_step(n2, k[K_S21] * p, k[K_G21] * p * p * abs(i2), dt, frozen, cap)
    if robust:
        st[S_M2] = _estimate_step(st[S_M2], k[K_SIG2] * p, k[K_GAM2] * p * varpi2 * s2, dt, frozen, cap)
        st[S_M3] = _estimate_step(st[S_M3], k[K_SIG3] * p, k[K_GAM3] * p * varpi3 * s3, dt, frozen, cap)
    st[S_EPS2], st[S_EPS3] = eps2, eps3
    st[S_Z1], st[S_Z2], st[S_Z3] = z1, z2, z3
    st[S_ALPHA1], st[S_ALPHA2], st[S_P] = alpha1, alpha2, p
    st[S_CHI2], st[S_CHI3], st[S_NUM], st[S_DU] = chi2, chi3, num, du
    st[S_CLOCK] += dt * (k[K_CLOCK_RATE] if du != 0.0 else 1.0)
    return u
