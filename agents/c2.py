"""C2: the output-constrained robust controller of the paper's ref. [33] (Shi and Xiang, 2024).

As listed in the paper (signs restored so that each law drives its error toward zero):

    z1 = y - yd, z2 = x2 - a2f, z3 = x3 - a3f, p1 = min(exp(beta t), p1_max)
    Fl = F1 + yd, Fu = F2 - yd   (so -Fl < z1 < Fu)
    s1 = p1 z1 / ((Fl + z1)(Fu - z1)), s2 = p1 z2, s3 = p1 z3
    eta1  = (Fl Fu + z1^2) / ((Fl + z1)(Fu - z1))^2
    gbar1 = -z1 (dFl Fu + Fl dFu + (dFu - dFl) z1) / ((Fl + z1)(Fu - z1))^2
    tau1 = gbar1^2, tau2 = da2f^2, tau3 = da3f^2
    chi11 = eta1^2 (dyd^2 + 1), chi12 = x2^2 + 1, chi13 = x3^2
    alpha1 = -s1 eta1 (k11 + beta + b1 tau1 + c1 chi11)
    alpha2 = -s2 (k12 + beta + b2 tau2 + c2 chi12 + eta1^2 s1^2)
    u      = -s3 (k13 + beta + b3 tau3 + c3 chi13 + z2^2) / g3
    da_jf  = -w_j eps_j

The reading that works, and why (each choice is a keyword of :class:`C2Params`; the literal
reading and each choice alone are run by experiments/reproduce_paper.py into variants.json):

1. ``filter_exponent=2``: the command-filter bandwidths grow with the gain, w_j p1^2 (C1's example
   listing uses the same p^2 growth). With the literal fixed w2 = 30, w3 = 20 rad/s inside loops
   whose gains grow to k12 p1 = 250 rad/s, the filters' phase lag destabilises the loop once p1 has
   grown: Example 1 leaves its bounds at t = 3.5 s. With w_j p1 the velocity loop (gain 250 rad/s,
   filter 200 rad/s, x3 loop 300 rad/s) has no phase margin left and chatters at the 1000 V guard.
2. ``scale_by_g3=True``: the last law is divided by the nominal g3, as C1's is. Literally (volts
   from an acceleration error) the loop gain is about g3 k13 p1 ~ 150 * 30 * 10 rad/s: the
   tracking still converges at a 0.1 ms period but the command chatters at the 1000 V guard.
3. p1 saturates at p1_max = 10 (Remark 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agents.integrators import filter_step
from hydro_env.jit import njit
from hydro_env.measurement import M_DF1, M_DF2, M_DYD, M_F1, M_F2, M_P1, M_P2, M_T, M_V, M_Y, M_YD
from hydro_env.normal_form import g3_of, x3_of
from hydro_env.params import P_PR, P_PS
from hydro_env.validation import check_fields, check_nonnegative, check_positive, check_range

(Q_K11, Q_K12, Q_K13, Q_W2, Q_W3, Q_BETA, Q_B1, Q_B2, Q_B3, Q_C1, Q_C2, Q_C3, Q_P1MAX,
 Q_SCALE_G3, Q_FEXP, Q_MINDROP, Q_ULIM) = range(17)
(T_INIT, T_A2F, T_A3F, T_S1, T_Z1, T_P1) = range(6)
N_C2_STATE = 6


@dataclass(frozen=True)
class C2Params:
    k11: float = 5.0
    k12: float = 25.0
    k13: float = 30.0
    w2: float = 30.0
    w3: float = 20.0
    beta: float = 0.6
    b1: float = 0.5
    b2: float = 0.05
    b3: float = 1e-4
    c1: float = 0.05
    c2: float = 0.2
    c3: float = 0.005
    p1_max: float = 10.0
    scale_by_g3: bool = True
    filter_exponent: float = 2.0
    min_drop_fraction: float = 1e-3
    u_limit: float = 1000.0
    name: str = "C2"

    def __post_init__(self) -> None:
        check_fields(self)
        for f in ("k11", "k12", "k13", "w2", "w3", "p1_max", "u_limit", "min_drop_fraction"):
            object.__setattr__(self, f, check_positive(f, getattr(self, f)))
        for f in ("beta", "b1", "b2", "b3", "c1", "c2", "c3"):
            object.__setattr__(self, f, check_nonnegative(f, getattr(self, f)))
        check_range("filter_exponent", self.filter_exponent, 0.0, 4.0)
        check_range("min_drop_fraction", self.min_drop_fraction, 1e-9, 0.5)

    def to_array(self) -> np.ndarray:
        return np.array([self.k11, self.k12, self.k13, self.w2, self.w3, self.beta, self.b1,
                         self.b2, self.b3, self.c1, self.c2, self.c3, self.p1_max,
                         float(self.scale_by_g3), self.filter_exponent,
                         self.min_drop_fraction, self.u_limit])


@njit
def c2_step(meas, nom, k, st, dt):
    t = meas[M_T]
    p1 = min(math.exp(k[Q_BETA] * t), k[Q_P1MAX])
    yd, dyd = meas[M_YD], meas[M_DYD]
    fl = meas[M_F1] + yd
    fu = meas[M_F2] - yd
    dfl = meas[M_DF1] + dyd
    dfu = meas[M_DF2] - dyd
    d = 1e-6 * (fl + fu)
    z1 = min(max(meas[M_Y] - yd, -fl + d), fu - d)
    x2 = meas[M_V]
    x3 = x3_of(meas[M_P1], meas[M_P2], nom)
    ab = (fl + z1) * (fu - z1)
    s1 = p1 * z1 / ab
    eta1 = (fl * fu + z1 * z1) / (ab * ab)
    gbar1 = -z1 * (dfl * fu + fl * dfu + (dfu - dfl) * z1) / (ab * ab)
    beta = k[Q_BETA]
    alpha1 = -s1 * eta1 * (k[Q_K11] + beta + k[Q_B1] * gbar1 * gbar1
                           + k[Q_C1] * eta1 * eta1 * (dyd * dyd + 1.0))
    growth = p1 ** k[Q_FEXP]
    if st[T_INIT] < 0.5:
        st[T_A2F] = alpha1
    a2f_new, da2f = filter_step(st[T_A2F], alpha1, k[Q_W2] * growth, dt)
    z2 = x2 - st[T_A2F]
    s2 = p1 * z2
    alpha2 = -s2 * (k[Q_K12] + beta + k[Q_B2] * da2f * da2f + k[Q_C2] * (x2 * x2 + 1.0)
                    + eta1 * eta1 * s1 * s1)
    if st[T_INIT] < 0.5:
        st[T_A3F] = alpha2
        st[T_INIT] = 1.0
    a3f_new, da3f = filter_step(st[T_A3F], alpha2, k[Q_W3] * growth, dt)
    z3 = x3 - st[T_A3F]
    s3 = p1 * z3
    num = -s3 * (k[Q_K13] + beta + k[Q_B3] * da3f * da3f + k[Q_C3] * x3 * x3 + z2 * z2)
    if k[Q_SCALE_G3] > 0.5:
        min_drop = k[Q_MINDROP] * (nom[P_PS] - nom[P_PR])
        u = num / g3_of(num, meas[M_Y], meas[M_P1], meas[M_P2], nom, min_drop)
    else:
        u = num
    if not math.isfinite(u):
        u = 0.0
    u = min(max(u, -k[Q_ULIM]), k[Q_ULIM])
    st[T_A2F] = a2f_new
    st[T_A3F] = a3f_new
    st[T_S1], st[T_Z1], st[T_P1] = s1, z1, p1
    return u
