"""The learner's observation: order-one features with finite bounds, built from the measurement.

Index: meaning (scale)
 0 symlog(e_meas / error_scale), e_meas = y_meas - yd   (symlog(x) = sign(x) log(1 + |x|))
 1 symlog((v_meas - dyd) / (error_scale * omega_ref))
 2 y_meas / y_scale,  3 yd / y_scale                      (y_scale = largest bound extent)
 4 dyd / (a omega_ref),  5 ddyd / (a omega_ref^2)         (a = reference amplitude)
 6 (y_meas + F1) / y_scale,  7 (F2 - y_meas) / y_scale     (margins to the bounds)
 8, 9 P1, P2 mapped from [Pr, Ps] to [-1, 1]
10, 11 sin, cos(omega_ref t)                               (reference phase)
12 t / duration,  13 previous action (in [-1, 1])
Every entry is clipped to [-OBS_LIMIT, OBS_LIMIT]; measurement noise makes the observation noisy.

Layouts (:data:`OBSERVATION_LAYOUTS`, the env's ``observation`` argument):

- ``"full"`` (the default): all of the above, scaled by the scenario's own reference (its amplitude
  a and rate omega_ref), with the phase and the time;
- ``"deployable"``: only what a deployed controller has: no absolute time and no reference phase
  (slots 10-12 dropped), and the reference scales fixed (:data:`DEPLOYABLE_REFERENCE_SCALES`, 1 cm
  at pi rad/s) instead of the drawn reference's, so that one feature means one physical quantity
  on every scenario of a family. A policy trained on it cannot index a trajectory by time.
"""

from __future__ import annotations

import math

import numpy as np

from hydro_env.jit import njit
from hydro_env.measurement import M_DDYD, M_DYD, M_F1, M_F2, M_P1, M_P2, M_T, M_V, M_Y, M_YD

OBS_LIMIT = 20.0
OBS_FIELDS = ("log_error", "log_error_rate", "y", "yd", "dyd", "ddyd", "margin_low", "margin_high",
              "p1", "p2", "sin_phase", "cos_phase", "time", "prev_action")
N_OBS = len(OBS_FIELDS)
# the observation's slots, named after OBS_FIELDS (the unpacking fails at import if the two disagree)
(OB_LOG_ERROR, OB_LOG_ERROR_RATE, OB_Y, OB_YD, OB_DYD, OB_DDYD, OB_MARGIN_LOW, OB_MARGIN_HIGH, OB_P1,
 OB_P2, OB_SIN_PHASE, OB_COS_PHASE, OB_TIME, OB_PREV_ACTION) = range(N_OBS)

# the layouts: name -> the fields kept, in order (each a subsequence of OBS_FIELDS)
TIME_FIELDS = ("sin_phase", "cos_phase", "time")
OBSERVATION_LAYOUTS: dict[str, tuple[str, ...]] = {
    "full": OBS_FIELDS,
    "deployable": tuple(f for f in OBS_FIELDS if f not in TIME_FIELDS),
}
# (amplitude [m], omega [rad/s]) that scale the reference features of the "deployable" layout
DEPLOYABLE_REFERENCE_SCALES = (0.01, math.pi)


def layout_index(layout: str) -> np.ndarray | None:
    """The slots of the full observation that ``layout`` keeps (None for the full layout itself)."""
    fields = OBSERVATION_LAYOUTS[layout]
    return None if fields == OBS_FIELDS else np.array([OBS_FIELDS.index(f) for f in fields])


# the layout of observation_scales(): the scales the features are divided by (see its docstring)
OBS_SCALE_FIELDS = ("error", "y", "velocity", "acceleration", "omega", "duration", "ps", "pr")
N_OBS_SCALES = len(OBS_SCALE_FIELDS)
(SC_ERROR, SC_Y, SC_VELOCITY, SC_ACCELERATION, SC_OMEGA, SC_DURATION, SC_PS,
 SC_PR) = range(N_OBS_SCALES)


def observation_scales(error_scale: float, y_scale: float, amplitude: float, omega: float,
                       duration: float, ps: float, pr: float) -> np.ndarray:
    """The scales of :func:`learner_observation`, layout OBS_SCALE_FIELDS: error_scale [m],
    y_scale [m], the reference's velocity [m/s] and acceleration [m/s^2] scales (its amplitude,
    at least error_scale, times omega and omega^2), omega [rad/s], duration [s], Ps and Pr [Pa]."""
    amp = max(amplitude, error_scale)
    s = np.zeros(N_OBS_SCALES)
    s[SC_ERROR], s[SC_Y], s[SC_VELOCITY] = error_scale, y_scale, amp * omega
    s[SC_ACCELERATION], s[SC_OMEGA], s[SC_DURATION] = amp * omega * omega, omega, duration
    s[SC_PS], s[SC_PR] = ps, pr
    return s


def deployable_scales(scales: np.ndarray) -> np.ndarray:
    """``scales`` (of :func:`observation_scales`) with the reference's rate scales replaced by the
    fixed :data:`DEPLOYABLE_REFERENCE_SCALES` (the "deployable" layout)."""
    amp, w = DEPLOYABLE_REFERENCE_SCALES
    amp = max(amp, float(scales[SC_ERROR]))
    s = np.array(scales, dtype=np.float64)
    s[SC_VELOCITY], s[SC_ACCELERATION], s[SC_OMEGA] = amp * w, amp * w * w, w
    return s


@njit
def symlog(x):
    return math.copysign(math.log1p(abs(x)), x)


@njit
def learner_observation(meas, prev_action, s, obs):
    """obs[:] = the features of the measurement meas (layout OBS_FIELDS), s = observation_scales()."""
    es, ys = s[SC_ERROR], s[SC_Y]
    y = meas[M_Y]
    half = 0.5 * (s[SC_PS] - s[SC_PR])
    mid = 0.5 * (s[SC_PS] + s[SC_PR])
    obs[OB_LOG_ERROR] = symlog((y - meas[M_YD]) / es)
    obs[OB_LOG_ERROR_RATE] = symlog((meas[M_V] - meas[M_DYD]) / (es * s[SC_OMEGA]))
    obs[OB_Y] = y / ys
    obs[OB_YD] = meas[M_YD] / ys
    obs[OB_DYD] = meas[M_DYD] / s[SC_VELOCITY]
    obs[OB_DDYD] = meas[M_DDYD] / s[SC_ACCELERATION]
    obs[OB_MARGIN_LOW] = (y + meas[M_F1]) / ys
    obs[OB_MARGIN_HIGH] = (meas[M_F2] - y) / ys
    obs[OB_P1] = (meas[M_P1] - mid) / half
    obs[OB_P2] = (meas[M_P2] - mid) / half
    obs[OB_SIN_PHASE] = math.sin(s[SC_OMEGA] * meas[M_T])
    obs[OB_COS_PHASE] = math.cos(s[SC_OMEGA] * meas[M_T])
    obs[OB_TIME] = meas[M_T] / s[SC_DURATION]
    obs[OB_PREV_ACTION] = prev_action
    for i in range(obs.shape[0]):
        v = obs[i]
        if not math.isfinite(v):
            v = 0.0  # cannot happen for finite measurements; guards the learner all the same
        obs[i] = min(max(v, -OBS_LIMIT), OBS_LIMIT)
