"""The prescribed-time function (eq. 13): p = eta / ((tP - t)^2 + bf) before tP, eta / bf after."""

from __future__ import annotations

from hydro_env.jit import njit


@njit
def prescribed_time(t, t_p, eta, bf):
    """(p, dp/dt). p rises from eta/(tP^2 + bf) to eta/bf at tP and stays there."""
    if t < t_p:
        p = eta / ((t_p - t) ** 2 + bf)
        return p, 2.0 * (t_p - t) * p * p / eta
    return eta / bf, 0.0
