"""Closed-loop batch rollouts: the environment's core and a scripted controller in one compiled loop.

Bit-for-bit the same arithmetic as running the controller as a policy on ``HydroServo-v0``: the same
``control_step`` kernel, the same saturation (:func:`hydro_env.saturation.saturate`), and the same
noise stream when the normals come from the environment's generator (:func:`env_normals`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.controller import ScriptedController, controller_step
from agents.mpc import MPCController
from hydro_env.core import (
    CoreArrays,
    EpisodeSpec,
    KernelModel,
    SimArrays,
    control_step,
    new_sim,
    observe,
    observe_sim,
    step_sim,
)
from hydro_env.dynamics import X_P1, X_P2, X_V, X_Y
from hydro_env.jit import njit
from hydro_env.measurement import M_F1, M_F2, M_YD
from hydro_env.saturation import saturate
from hydro_env.scenario import Scenario
from hydro_env.termination import STATUS_CONSTRAINT, STATUS_OK

# logged columns
L_T, L_Y, L_V, L_P1, L_P2, L_YD, L_F1, L_F2, L_U, L_UCMD, L_E = range(11)
N_LOG = 11


@njit
def _log_row(log, diag, k, t, x, meas, u, u_cmd, err, cstate):
    log[k, L_T] = t
    log[k, L_Y] = x[X_Y]
    log[k, L_V] = x[X_V]
    log[k, L_P1] = x[X_P1]
    log[k, L_P2] = x[X_P2]
    log[k, L_YD] = meas[M_YD]
    log[k, L_F1] = meas[M_F1]
    log[k, L_F2] = meas[M_F2]
    log[k, L_U] = u
    log[k, L_UCMD] = u_cmd
    log[k, L_E] = err
    for j in range(diag.shape[1]):
        diag[k, j] = cstate[j]


@njit
def _rollout(controller_args, model_args, episode_args, sim_args, n_steps, normals, log, diag):
    """n_steps periods of the controller (kind, params, state, nominal) on the plant; normals[k] is
    period k's draw (row 0 the reset's)."""
    kind, cparams, cstate, nominal, held = controller_args
    model, ep, s = KernelModel(*model_args), EpisodeSpec(*episode_args), SimArrays(*sim_args)
    x, meas, dt = s.x, s.meas, ep.dt
    observe(0.0, model, SimArrays(x, s.work, normals[0], meas, s.out))
    status = STATUS_OK
    n = 0
    u = 0.0
    u_cmd = 0.0
    for k in range(n_steps):
        t = k * dt
        u_cmd = controller_step(kind, meas, nominal, cparams, cstate, dt, held)
        u = saturate(u_cmd, ep.u_max)
        _log_row(log, diag, k, t, x, meas, u, u_cmd, x[X_Y] - meas[M_YD], cstate)
        status = control_step(t, u, model, SimArrays(x, s.work, normals[k + 1], meas, s.out))
        n = k + 1
        if status != STATUS_OK:
            break
    # the final sample repeats the last command
    _log_row(log, diag, n, n * dt, x, meas, u, u_cmd, x[X_Y] - meas[M_YD], cstate)
    return status, n


@dataclass
class Trajectory:
    """A rollout's samples at the control period: columns L_*, controller diagnostics, status."""

    log: np.ndarray
    diag: np.ndarray
    status: int
    n_steps: int
    controller: str
    stats: dict[str, Any] | None = None  # a controller object's own figures (MPCController.stats())

    def __getitem__(self, col: int) -> np.ndarray:
        return self.log[: self.n_steps + 1, col]

    @property
    def violated(self) -> bool:
        return self.status == STATUS_CONSTRAINT


def env_normals(sc: Scenario, n_steps: int, seed: int | None) -> np.ndarray:
    """The standard normals HydroServo-v0 would draw for ``reset(seed=seed)`` then n_steps steps."""
    normals = np.zeros((n_steps + 1, 4))
    if sc.noise.is_noisy:
        from gymnasium.utils import seeding

        rng, _ = seeding.np_random(seed)
        # one call fills the rows in order: the same stream as n_steps + 1 calls of standard_normal(4)
        rng.standard_normal(out=normals)
    return normals


def rollout(controller: ScriptedController | MPCController, sc: Scenario, *, seed: int | None = 0,
            y0: float | None = None, duration: float | None = None) -> Trajectory:
    """Run ``controller`` on scenario ``sc`` from reset; returns the logged trajectory.

    A controller object (not a ScriptedController: the MPC) runs in a Python loop over the same
    control_step kernel, saturation and noise stream; its ``stats()``, if any, land in ``stats``."""
    core = CoreArrays.from_scenario(sc, y0=y0)
    n_steps = core.n_steps if duration is None else int(round(duration / core.dt))
    controller.reset()
    normals = env_normals(sc, n_steps, seed)
    log = np.zeros((n_steps + 1, N_LOG))
    diag = np.zeros((n_steps + 1, controller.state.shape[0]))
    if not isinstance(controller, ScriptedController):
        status, n = _object_rollout(controller, core, n_steps, normals, log, diag)
        stats = controller.stats() if hasattr(controller, "stats") else None
        return Trajectory(log, diag, int(status), int(n), controller.name, stats)
    ctrl = (controller.kind, controller.params, controller.state, controller.nominal, controller.held)
    status, n = _rollout(ctrl, core.model_args, core.episode_args, tuple(new_sim(core.x0)), n_steps,
                         normals, log, diag)
    return Trajectory(log, diag, int(status), int(n), controller.name)


@njit
def _saturate(u_cmd, u_max):
    return saturate(u_cmd, u_max)


def _object_rollout(controller: Any, core: CoreArrays, n_steps: int, normals: np.ndarray, log: np.ndarray,
                    diag: np.ndarray) -> tuple[int, int]:
    """:func:`_rollout` for a controller object: the same kernels, called period by period."""
    sim = new_sim(core.x0)
    model, dt, u_max = core.model_args, core.dt, core.u_max
    x, work, meas, out = sim.x, sim.work, sim.meas, sim.out
    observe_sim(0.0, model, (x, work, normals[0], meas, out))
    status = STATUS_OK
    n = 0
    u = u_cmd = 0.0
    for k in range(n_steps):
        t = k * dt
        u_cmd = float(controller(meas))
        u = _saturate(u_cmd, u_max)
        _log_row(log, diag, k, t, x, meas, u, u_cmd, x[X_Y] - meas[M_YD], controller.state)
        status = step_sim(t, u, *model, x, work, normals[k + 1], meas, out)
        n = k + 1
        if status != STATUS_OK:
            break
    _log_row(log, diag, n, n * dt, x, meas, u, u_cmd, x[X_Y] - meas[M_YD], controller.state)
    return status, n

