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
"""

from __future__ import annotations

import math

import numpy as np

from hydro_env.jit import njit
from hydro_env.measurement import M_DDYD, M_DYD, M_F1, M_F2, M_P1, M_P2, M_T, M_V, M_Y, M_YD

N_OBS = 14
OBS_LIMIT = 20.0
OBS_FIELDS = ("log_error", "log_error_rate", "y", "yd", "dyd", "ddyd", "margin_low", "margin_high",
              "p1", "p2", "sin_phase", "cos_phase", "time", "prev_action")
S_ES, S_YS, S_VS, S_AS, S_W, S_T, S_PS, S_PR = range(8)


def observation_scales(error_scale: float, y_scale: float, amplitude: float, omega: float,
                       duration: float, ps: float, pr: float) -> np.ndarray:
    amp = max(amplitude, error_scale)
    return np.array([error_scale, y_scale, amp * omega, amp * omega * omega, omega, duration, ps, pr])


@njit
def symlog(x):
    return math.copysign(math.log1p(abs(x)), x)


@njit
def learner_observation(meas, prev_action, s, obs):
    es, ys = s[S_ES], s[S_YS]
    y = meas[M_Y]
    half = 0.5 * (s[S_PS] - s[S_PR])
    mid = 0.5 * (s[S_PS] + s[S_PR])
    obs[0] = symlog((y - meas[M_YD]) / es)
    obs[1] = symlog((meas[M_V] - meas[M_DYD]) / (es * s[S_W]))
    obs[2] = y / ys
    obs[3] = meas[M_YD] / ys
    obs[4] = meas[M_DYD] / s[S_VS]
    obs[5] = meas[M_DDYD] / s[S_AS]
    obs[6] = (y + meas[M_F1]) / ys
    obs[7] = (meas[M_F2] - y) / ys
    obs[8] = (meas[M_P1] - mid) / half
    obs[9] = (meas[M_P2] - mid) / half
    obs[10] = math.sin(s[S_W] * meas[M_T])
    obs[11] = math.cos(s[S_W] * meas[M_T])
    obs[12] = meas[M_T] / s[S_T]
    obs[13] = prev_action
    for i in range(obs.shape[0]):
        v = obs[i]
        if not math.isfinite(v):
            v = 0.0  # cannot happen for finite measurements; guards the learner all the same
        obs[i] = min(max(v, -OBS_LIMIT), OBS_LIMIT)
