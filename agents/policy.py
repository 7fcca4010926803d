"""Scripted controllers as policies on HydroServo-v0, with Stable-Baselines3's predict() shape."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from agents.controller import CONTROLLERS, ScriptedController, make_controller
from agents.mpc import MPCController
from hydro_env.env import HydroServoEnv


class ScriptedPolicy:
    """Runs a scripted controller on an environment, one call per control period.

    ``predict(obs, state, episode_start, deterministic)`` returns ``(action, state)`` like an SB3
    model. The controller reads the raw SI measurement of the bound environment
    (``env.unwrapped.measurement``), not the learner's observation, so it sees exactly what a real
    controller would; the action is the voltage over u_max (the environment saturates it). The
    controller is reset when the environment was reset since its last call (seen through
    ``env.episode_count``), at ``episode_start``, and by :meth:`reset`: one policy serves any
    number of episodes without carrying a controller state from one into the next.
    """

    def __init__(self, controller: ScriptedController | MPCController | str, env: gym.Env) -> None:
        base = env.unwrapped
        if not isinstance(base, HydroServoEnv):
            raise TypeError(f"ScriptedPolicy needs a HydroServo-v0 env, got {type(base).__name__}")
        self.env = base
        if not isinstance(controller, (str, ScriptedController, MPCController)):
            raise TypeError(f"controller = {controller!r} is refused; accepted: a name in "
                            f"{list(CONTROLLERS)}, a ScriptedController or an MPCController")
        self.controller = (make_controller(controller, base.scenario)
                           if isinstance(controller, str) else controller)
        self._episode: int | None = None  # env.episode_count when the controller was last reset

    def reset(self) -> None:
        self.controller.reset()
        self._episode = self.env.episode_count

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        if self.env.episode_count != self._episode or (episode_start is not None and np.any(episode_start)):
            self.reset()
        u = self.controller(self.env.sim.meas)
        return np.array([u / self.env.core.u_max], dtype=np.float64), state
