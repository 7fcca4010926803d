"""Discrete updates of the controllers' own states over one control period dt (input held).

Why not explicit Euler: after tP the command filters' pole is w p^k (3000 rad/s for w = 30, k = 2,
p = 10), and w p^k dt = 3 at dt = 1 ms, beyond Euler's stability limit of 2. Every controller state
here has the form dx/dt = -a x + r with a >= 0 (the filter pole, kappa p, sigma p) and r held over
the period, and is advanced by the exact solution of that form (the exponential-Euler step), which is
stable for any a dt and equals Euler for a dt -> 0.
"""

from __future__ import annotations

import math

from hydro_env.jit import njit


@njit
def exp_step(x, a, r, dt):
    """x(t + dt) for dx/dt = -a x + r with a >= 0 and r constant over dt."""
    ad = a * dt
    if ad < 1e-9:
        return x + (r - a * x) * dt
    e = math.exp(-ad)
    return x * e + (1.0 - e) * (r / a)


@njit
def filter_step(xf, target, a, dt):
    """First-order command filter dxf/dt = -a (xf - target), exact over dt.

    Returns (new xf, mean slope over the period). The mean slope (xf_new - xf)/dt is the filter's
    derivative estimate: it equals -a (xf - target) for a dt -> 0 and, unlike that expression, stays
    equal to the input's rate when a dt >> 1 (sampled at 1 ms, the pointwise value overestimates a
    ramp's slope by a factor of a dt / (1 - exp(-a dt)) ~ 3 after tP).
    """
    ad = a * dt
    if ad < 1e-9:
        d = -a * (xf - target)
        return xf + d * dt, d
    new = target + (xf - target) * math.exp(-ad)
    return new, (new - xf) / dt
