"""The PID of the paper's Example 3: u = kp e + ki int e dt + kd de/dt, e = yd - y.

de/dt is taken as dyd - v_meas (the measured velocity) rather than a finite difference of the noisy
position, and the integral advances by the rectangle rule at the control period. No anti-windup:
the paper's PID is the textbook one, saturated at +-10 V by the environment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydro_env.jit import njit
from hydro_env.measurement import M_DYD, M_V, M_Y, M_YD
from hydro_env.validation import check_nonnegative

N_PID_STATE = 2  # integral of e [m s], last e [m]


@dataclass(frozen=True)
class PIDParams:
    kp: float = 6.0
    ki: float = 130.0
    kd: float = 1.0
    name: str = "PID"

    def __post_init__(self) -> None:
        for f in ("kp", "ki", "kd"):
            object.__setattr__(self, f, check_nonnegative(f, getattr(self, f)))

    def to_array(self) -> np.ndarray:
        return np.array([self.kp, self.ki, self.kd])


@njit
def pid_step(meas, nom, k, st, dt):
    e = meas[M_YD] - meas[M_Y]
    de = meas[M_DYD] - meas[M_V]
    u = k[0] * e + k[1] * st[0] + k[2] * de
    st[0] += e * dt
    st[1] = e
    return u
