"""The compiled batch step: one control period (or a reset) of each of N plants of one scenario.

The per-plant arithmetic is the single environment's own kernel, :func:`hydro_env.core.control_step`,
looped over the plants; :class:`hydro_env.batch_core.BatchCore` holds the arrays it works on.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from hydro_env.constraint import bound_margin
from hydro_env.core import (
    O_ERROR,
    O_MARGIN,
    O_REWARD,
    EpisodeSpec,
    KernelModel,
    SimArrays,
    control_step,
    observe,
)
from hydro_env.dynamics import X_Y
from hydro_env.jit import njit
from hydro_env.measurement import M_F1, M_F2, M_YD
from hydro_env.observation import N_OBS, learner_observation
from hydro_env.saturation import clip_unit_kernel
from hydro_env.termination import STATUS_OK, end_of_period_kernel

MODE_SKIP, MODE_STEP, MODE_RESET = 0, 1, 2
# columns of BatchArrays.result
B_ERROR, B_MARGIN, B_REWARD, B_U, B_UREQ = range(5)
N_BOUT = 5


class BatchArrays(NamedTuple):
    """The per-env episode arrays of a batch beside its :class:`hydro_env.core.SimArrays`."""

    k: np.ndarray            # (N,) int64, control periods done in the episode
    prev_action: np.ndarray  # (N,) the last applied action in [-1, 1]
    status: np.ndarray       # (N,) int64, the last period's status (hydro_env.termination)
    terminated: np.ndarray   # (N,) bool
    truncated: np.ndarray    # (N,) bool
    saturated: np.ndarray    # (N,) bool, the last action was outside [-1, 1]
    result: np.ndarray       # (N, N_BOUT), B_* columns: error m, margin m, reward, u V, u_requested V
    obs: np.ndarray          # (N, N_OBS), the learner's observation


def new_batch_arrays(n: int) -> BatchArrays:
    return BatchArrays(k=np.zeros(n, dtype=np.int64), prev_action=np.zeros(n),
                       status=np.zeros(n, dtype=np.int64), terminated=np.zeros(n, dtype=np.bool_),
                       truncated=np.zeros(n, dtype=np.bool_), saturated=np.zeros(n, dtype=np.bool_),
                       result=np.zeros((n, N_BOUT)), obs=np.zeros((n, N_OBS)))


@njit
def batch_control_step(mode, actions, x0, model_args, episode_args, sim_args, batch_args):
    """One control period (mode MODE_STEP) or a reset (MODE_RESET) of each env i; MODE_SKIP: untouched.

    ``model_args``, ``episode_args``, ``sim_args`` and ``batch_args`` are ``tuple()`` of a
    KernelModel, an EpisodeSpec, a batched SimArrays and a BatchArrays. The same arithmetic as
    ``HydroServoEnv.step`` / ``reset``: actions[i, 0] in [-1, 1] (saturated here), normals[i]
    drawn by the caller. result[i] = [true error, margin, reward (with the termination penalty),
    applied voltage, requested voltage]; for a
    reset [error, margin, 0, 0, 0].
    """
    model, ep = KernelModel(*model_args), EpisodeSpec(*episode_args)
    sims = SimArrays(*sim_args)
    b = BatchArrays(*batch_args)
    out = b.result
    for i in range(mode.shape[0]):
        m = mode[i]
        sim = SimArrays(sims.x[i], sims.work[i], sims.normals[i], sims.meas[i], sims.out[i])
        if m == MODE_STEP:
            a = actions[i, 0]
            a_sat = clip_unit_kernel(a)
            u = a_sat * ep.u_max
            st = control_step(b.k[i] * ep.dt, u, model, sim)
            b.k[i] += 1
            b.prev_action[i] = a_sat
            reward, term, trunc = end_of_period_kernel(st, b.k[i], ep.n_steps, sim.out[O_REWARD],
                                                       ep.penalty)
            b.status[i] = st
            b.terminated[i] = term
            b.truncated[i] = trunc
            b.saturated[i] = u != a * ep.u_max
            out[i, B_ERROR] = sim.out[O_ERROR]
            out[i, B_MARGIN] = sim.out[O_MARGIN]
            out[i, B_REWARD] = reward
            out[i, B_U] = u
            out[i, B_UREQ] = a * ep.u_max
            learner_observation(sim.meas, a_sat, ep.obs_scales, b.obs[i])
        elif m == MODE_RESET:
            xi, mi = sim.x, sim.meas
            for j in range(xi.shape[0]):  # a loop, not xi[:] = x0[i] (see agents/residual.py)
                xi[j] = x0[i, j]
            b.k[i] = 0
            b.prev_action[i] = 0.0
            observe(0.0, model, sim)
            b.status[i] = STATUS_OK
            b.terminated[i] = False
            b.truncated[i] = False
            b.saturated[i] = False
            out[i, B_ERROR] = xi[X_Y] - mi[M_YD]
            out[i, B_MARGIN] = bound_margin(xi[X_Y], mi[M_F1], mi[M_F2])
            out[i, B_REWARD] = 0.0
            out[i, B_U] = 0.0
            out[i, B_UREQ] = 0.0
            learner_observation(mi, 0.0, ep.obs_scales, b.obs[i])


@njit
def all_finite(a):
    for v in a.flat:
        if not math.isfinite(v):
            return False
    return True


__all__ = ["BatchArrays", "B_ERROR", "B_MARGIN", "B_REWARD", "B_U", "B_UREQ", "MODE_RESET", "MODE_SKIP",
           "MODE_STEP", "N_BOUT", "all_finite", "batch_control_step", "new_batch_arrays"]
