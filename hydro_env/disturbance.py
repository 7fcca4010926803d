"""Time-varying parameters B(t), beta_e(t) and disturbances d1(t), q1(t), q2(t) of the true plant.

The paper uses them (Assumption 2: bounded) but does not give their profiles; each is a bounded,
smooth sinusoid here, a choice documented in the README:

    B(t)  = B  * (1 + damping_rel * sin(damping_omega t))
    be(t) = be * (1 + bulk_rel * sin(bulk_omega t))
    d1(t) = force_amp [N] * sin(force_omega t)
    q1(t) = flow_amp [m^3/s] * sin(flow_omega t),  q2(t) = flow_amp * cos(flow_omega t)
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from hydro_env.jit import njit
from hydro_env.validation import check_nonnegative, check_positive, check_range

N_DIST = 8


@dataclass(frozen=True)
class Disturbance:
    damping_rel: float = 0.0
    damping_omega: float = 1.0
    bulk_rel: float = 0.0
    bulk_omega: float = 1.0
    force_amp: float = 0.0
    force_omega: float = math.pi
    flow_amp: float = 0.0
    flow_omega: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "damping_rel", check_range("damping_rel", self.damping_rel, 0.0, 0.9))
        object.__setattr__(self, "bulk_rel", check_range("bulk_rel", self.bulk_rel, 0.0, 0.9))
        object.__setattr__(self, "force_amp", check_nonnegative("force_amp", self.force_amp))
        object.__setattr__(self, "flow_amp", check_nonnegative("flow_amp", self.flow_amp))
        for name in ("damping_omega", "bulk_omega", "force_omega", "flow_omega"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))

    def to_array(self) -> np.ndarray:
        return np.array([getattr(self, f.name) for f in dataclasses.fields(self)])


@njit
def disturbance_eval(d, t, out):
    """out[:] = B(t)/B, be(t)/be, d1(t) [N], q1(t), q2(t) [m^3/s]."""
    out[0] = 1.0 + d[0] * math.sin(d[1] * t)
    out[1] = 1.0 + d[2] * math.sin(d[3] * t)
    out[2] = d[4] * math.sin(d[5] * t)
    out[3] = d[6] * math.sin(d[7] * t)
    out[4] = d[6] * math.cos(d[7] * t)
