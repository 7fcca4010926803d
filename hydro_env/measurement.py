"""Layout of the raw measurement that scripted controllers receive, in SI units.

What a real controller would see: measured (noisy) y [m], v [m/s], P1, P2 [Pa]; the reference yd and
its first two derivatives [m, m/s, m/s^2]; the bounds F1, dF1/dt, F2, dF2/dt [m, m/s]; time t [s].
The environment's ``measurement`` property returns this 12-vector; ``MEASUREMENT_FIELDS`` names it.
"""

from __future__ import annotations

import math

from hydro_env.jit import njit

MEASUREMENT_FIELDS = ("y", "v", "P1", "P2", "yd", "dyd", "ddyd", "F1", "dF1", "F2", "dF2", "t")
N_MEAS = len(MEASUREMENT_FIELDS)
# the slots, named after MEASUREMENT_FIELDS (the unpacking fails at import if the two disagree)
M_Y, M_V, M_P1, M_P2, M_YD, M_DYD, M_DDYD, M_F1, M_DF1, M_F2, M_DF2, M_T = range(N_MEAS)


@njit
def measurement_finite(meas) -> bool:
    """Whether every entry of the measurement is finite. ``agents.controller.controller_step`` gives
    the model-based laws a non-finite one (a sensor dropout) as 0 V with their states held, so that
    they resume from their last finite state instead of carrying NaN states for good."""
    for i in range(N_MEAS):
        if not math.isfinite(meas[i]):
            return False
    return True
