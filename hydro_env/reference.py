"""Reference trajectories yd(t) with analytic first and second derivatives.

The paper's references are all  yd = a * sin(w t + phase) * (1 - exp(-t / tau)); the soft start
makes yd(0) = dyd(0) = 0 so the loop starts from rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hydro_env.jit import njit
from hydro_env.validation import check_nonnegative, check_positive, check_range

R_AMP, R_OMEGA, R_PHASE, R_TAU = range(4)
N_REF = 4


@dataclass(frozen=True)
class SineReference:
    """yd(t) = amplitude [m] * sin(omega [rad/s] * t + phase [rad]) * (1 - exp(-t / rise_time [s]))."""

    amplitude: float = 0.5
    omega: float = math.pi
    phase: float = 0.0
    rise_time: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", check_nonnegative("amplitude", self.amplitude))
        object.__setattr__(self, "omega", check_positive("omega", self.omega))
        object.__setattr__(self, "phase", check_range("phase", self.phase, -10.0, 10.0))
        object.__setattr__(self, "rise_time", check_positive("rise_time", self.rise_time))

    def to_array(self) -> np.ndarray:
        return np.array([self.amplitude, self.omega, self.phase, self.rise_time])

    def __call__(self, t: float) -> tuple[float, float, float]:
        out = np.empty(3)
        reference_eval(self.to_array(), float(t), out)
        return float(out[0]), float(out[1]), float(out[2])


@njit
def reference_eval(r, t, out):
    """out[:] = yd, dyd/dt, d2yd/dt2 at time t [s]."""
    a, w, ph, tau = r[R_AMP], r[R_OMEGA], r[R_PHASE], r[R_TAU]
    s = math.sin(w * t + ph)
    c = math.cos(w * t + ph)
    e = math.exp(-t / tau)
    g = 1.0 - e
    dg = e / tau
    ddg = -e / (tau * tau)
    out[0] = a * s * g
    out[1] = a * (w * c * g + s * dg)
    out[2] = a * (-w * w * s * g + 2.0 * w * c * dg + s * ddg)
