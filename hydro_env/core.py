"""The one simulation core: a scenario packed into arrays, and the compiled control-period step.

Everything that simulates the plant goes through :func:`control_step`: the environment, the
vectorised environments, the residual wrapper's compiled block and the batch rollouts of
``agents.rollout``, so there is one implementation of the dynamics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydro_env.bounds import bounds_eval
from hydro_env.constraint import bound_margin
from hydro_env.dynamics import STATUS_NUMERICAL, STATUS_OK, WORK_SHAPE, advance_period
from hydro_env.jit import njit
from hydro_env.measurement import M_DDYD, M_DF2, M_F1, M_F2, M_T, M_YD, N_MEAS
from hydro_env.noise import measure
from hydro_env.observation import observation_scales
from hydro_env.reference import reference_eval
from hydro_env.reward import tracking_reward
from hydro_env.scenario import Scenario
from hydro_env.validation import check_range

STATUS_CONSTRAINT = 2
TERMINATION = {STATUS_NUMERICAL: "numerical", STATUS_CONSTRAINT: "constraint"}
# control_step's scalar outputs
O_ERROR, O_MARGIN, O_REWARD = range(3)


@dataclass(frozen=True, eq=False)
class CoreArrays:
    """A scenario as the float arrays the kernels read (true plant; nominal plant for controllers)."""

    plant: np.ndarray
    nominal: np.ndarray
    ref: np.ndarray
    bounds: np.ndarray
    dist: np.ndarray
    noise: np.ndarray
    obs_scales: np.ndarray
    x0: np.ndarray
    n_sub: int
    h: float
    dt: float
    n_steps: int
    u_max: float
    error_scale: float
    noisy: bool

    @classmethod
    def from_scenario(cls, sc: Scenario, y0: float | None = None) -> CoreArrays:
        tp = sc.true_plant
        y, v, p1, p2 = sc.initial_state
        if y0 is not None:
            f1, _, f2, _ = sc.bounds(0.0)
            y = check_range("y0", y0, -f1, f2, low_open=True, high_open=True)
        ref = sc.reference
        return cls(
            plant=tp.to_array(), nominal=sc.plant.to_array(), ref=ref.to_array(),
            bounds=sc.bounds.to_array(), dist=sc.disturbance.to_array(), noise=sc.noise.to_array(),
            obs_scales=observation_scales(sc.error_scale, sc.y_scale, ref.amplitude, ref.omega,
                                          sc.duration, tp.supply_pressure, tp.return_pressure),
            x0=np.array([y, v, p1, p2, 0.0]), n_sub=sc.n_substeps, h=sc.substep,
            dt=sc.control_period, n_steps=sc.n_steps, u_max=sc.u_max, error_scale=sc.error_scale,
            noisy=sc.noise.is_noisy)


def new_work() -> np.ndarray:
    """The integrator's scratch for one plant (see hydro_env.dynamics.advance_period)."""
    return np.zeros(WORK_SHAPE)


@njit
def observe(t, x, normals, noise, ref, bnd, meas):
    """Fill the 12-vector measurement (see hydro_env.measurement) at time t from the true state x."""
    observe_schedule(t, ref, bnd, meas)
    measure(x, normals, noise, meas)


@njit
def observe_schedule(t, ref, bnd, meas):
    """The measurement's state-free part at time t: reference, bounds and their rates, t."""
    rbuf = meas[M_YD:M_DDYD + 1]
    reference_eval(ref, t, rbuf)
    bbuf = meas[M_F1:M_DF2 + 1]
    bounds_eval(bnd, t, bbuf)
    meas[M_T] = t


@njit
def control_step(t, x, u_cmd, n_sub, h, plant, dist, work, normals, noise, ref, bnd, meas,
                 error_scale, out):
    """Advance one control period from t under u_cmd; measure at t + n_sub h.

    Returns STATUS_OK, STATUS_NUMERICAL or STATUS_CONSTRAINT; out = [true error, margin, reward].
    """
    t1 = t + n_sub * h
    # the state-free part first: its sin/exp calls then overlap the integration's latency chain
    observe_schedule(t1, ref, bnd, meas)
    status = advance_period(t, x, u_cmd, n_sub, h, plant, dist, work)
    measure(x, normals, noise, meas)
    err = x[0] - meas[M_YD]
    margin = bound_margin(x[0], meas[M_F1], meas[M_F2])
    out[O_ERROR] = err
    out[O_MARGIN] = margin
    out[O_REWARD] = tracking_reward(err, error_scale)
    if status != STATUS_OK:
        return status
    if margin <= 0.0:
        return STATUS_CONSTRAINT
    return STATUS_OK


def initial_measurement(arrays: CoreArrays, x: np.ndarray, normals: np.ndarray) -> np.ndarray:
    meas = np.zeros(N_MEAS)
    observe(0.0, x, normals, arrays.noise, arrays.ref, arrays.bounds, meas)
    return meas
