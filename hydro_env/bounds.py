"""Time-varying output constraint  -F1(t) < y < F2(t)  with analytic derivatives.

Each bound is  F(t) = offset + amplitude * sin(omega * t + phase)  [m]; the paper's cosine upper
bounds are phase = pi/2. Both must stay positive, which is checked at construction.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from hydro_env.jit import njit
from hydro_env.validation import check_fields, check_nonnegative, check_positive, check_range


@dataclass(frozen=True)
class SineBound:
    """F(t) = offset [m] + amplitude [m] * sin(omega [rad/s] t + phase [rad]); requires offset > amplitude."""

    offset: float
    amplitude: float = 0.0
    omega: float = 1.0
    phase: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "offset", check_positive("offset", self.offset))
        amp = check_range("amplitude", self.amplitude, 0.0, self.offset, high_open=True)
        object.__setattr__(self, "amplitude", amp)
        object.__setattr__(self, "omega", check_positive("omega", self.omega))
        object.__setattr__(self, "phase", check_range("phase", self.phase, -10.0, 10.0))

    @property
    def minimum(self) -> float:
        return self.offset - self.amplitude

    @property
    def maximum(self) -> float:
        return self.offset + self.amplitude


@dataclass(frozen=True)
class OutputBounds:
    """Lower bound F1 (the constraint is y > -F1) and upper bound F2 (y < F2), both positive."""

    lower: SineBound
    upper: SineBound

    def __post_init__(self) -> None:
        check_fields(self)  # lower=None or "x" would fail later with an AttributeError

    def to_array(self) -> np.ndarray:
        """Layout: ``BD_LOWER + BD_*`` and ``BD_UPPER + BD_*`` (the SineBound fields in order)."""
        return np.array([getattr(b, n) for b in (self.lower, self.upper) for n in SINE_FIELDS])

    def __call__(self, t: float) -> tuple[float, float, float, float]:
        out = np.empty(4)
        bounds_eval(self.to_array(), float(t), out)
        return float(out[BO_F1]), float(out[BO_DF1]), float(out[BO_F2]), float(out[BO_DF2])

    @property
    def max_extent(self) -> float:
        return max(self.lower.maximum, self.upper.maximum)


# Layout of OutputBounds.to_array(): the lower bound's SineBound fields, then the upper's, in field
# order; of bounds_eval's output: F1, dF1/dt, F2, dF2/dt (the measurement's order, M_F1..M_DF2).
SINE_FIELDS = tuple(f.name for f in dataclasses.fields(SineBound))
N_SINE = len(SINE_FIELDS)
N_BOUNDS = 2 * N_SINE
BD_LOWER, BD_UPPER = 0, N_SINE  # where each bound's block starts
BD_OFFSET, BD_AMPLITUDE, BD_OMEGA, BD_PHASE = (SINE_FIELDS.index(n) for n in ("offset", "amplitude", "omega",
                                                                                "phase"))
BO_F1, BO_DF1, BO_F2, BO_DF2 = range(4)


def check_bounds_inside(bounds: OutputBounds, stroke: float) -> None:
    check_nonnegative("stroke", stroke)
    if bounds.max_extent > stroke:
        raise ValueError(f"output bounds reach {bounds.max_extent} m, outside the allowed range "
                         f"[0, stroke = {stroke}] m")


@njit
def bounds_eval(b, t, out):
    """out[BO_*] = F1, dF1/dt, F2, dF2/dt at time t [s]."""
    lo, up = BD_LOWER, BD_UPPER
    a1 = b[lo + BD_OMEGA] * t + b[lo + BD_PHASE]
    a2 = b[up + BD_OMEGA] * t + b[up + BD_PHASE]
    out[BO_F1] = b[lo + BD_OFFSET] + b[lo + BD_AMPLITUDE] * math.sin(a1)
    out[BO_DF1] = b[lo + BD_AMPLITUDE] * b[lo + BD_OMEGA] * math.cos(a1)
    out[BO_F2] = b[up + BD_OFFSET] + b[up + BD_AMPLITUDE] * math.sin(a2)
    out[BO_DF2] = b[up + BD_AMPLITUDE] * b[up + BD_OMEGA] * math.cos(a2)
