"""The paper's nonlinear conversion function (eq. 9-10) for the output constraint -F1 < y < F2.

    zeta = y / ((F1 + y)(F2 - y))
    dzeta/dt = mu1 dy/dt + mu2
    mu1 = (F1 F2 + y^2) / ((F1 + y)^2 (F2 - y)^2)
    mu2 = -y (dF1 F2 + F1 dF2 + (dF2 - dF1) y) / ((F1 + y)^2 (F2 - y)^2)

The minus sign of mu2, lost in the extraction, follows from differentiating zeta (tested by finite
differences). A measured y outside the bounds (noise, or a violation in progress) is clamped to
``inside_fraction`` of the way in, so that zeta stays finite; the environment ends such an episode.
"""

from __future__ import annotations

from hydro_env.jit import njit

INSIDE = 1e-6


@njit
def clamp_inside(y, f1, f2):
    d = INSIDE * (f1 + f2)
    return min(max(y, -f1 + d), f2 - d)


@njit
def zeta_mu(y, f1, df1, f2, df2):
    """(zeta, mu1, mu2) at y for the bounds F1, F2 and their rates."""
    a = f1 + y
    b = f2 - y
    den = a * a * b * b
    zeta = y / (a * b)
    mu1 = (f1 * f2 + y * y) / den
    mu2 = -y * (df1 * f2 + f1 * df2 + (df2 - df1) * y) / den
    return zeta, mu1, mu2
