"""``sac_env_fraction``: share of Stable-Baselines3 SAC training wall time spent inside ``env.step``."""

from __future__ import annotations

import time
from typing import Any

import gymnasium as gym

from agents.residual import make_residual_env
from experiments.bench.common import FULL, Budget


class StepTimer(gym.Wrapper):
    """Accumulates the wall time spent in the wrapped env's step()."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.step_time = 0.0
        self.steps = 0

    def step(self, action: Any):
        t0 = time.perf_counter()
        result = self.env.step(action)
        self.step_time += time.perf_counter() - t0
        self.steps += 1
        return result


def bench_sac(budget: Budget = FULL) -> dict[str, Any]:
    """SAC (MlpPolicy [64, 64], train_freq 1, one torch thread) on the residual voltage channel of
    example3."""
    import torch
    from stable_baselines3 import SAC

    torch.set_num_threads(1)
    timed = StepTimer(make_residual_env(scenario="example3", channel="voltage"))
    model = SAC("MlpPolicy", timed, policy_kwargs={"net_arch": [64, 64]},
                learning_starts=budget.sac_learning_starts, train_freq=1, seed=0, verbose=0, device="cpu")
    t0 = time.perf_counter()
    model.learn(total_timesteps=budget.sac_timesteps)
    wall = time.perf_counter() - t0
    return {"sac_env_fraction": timed.step_time / wall,
            "sac": {"env": "residual voltage channel on example3", "timesteps": budget.sac_timesteps,
                    "learning_starts": budget.sac_learning_starts, "wall_s": wall,
                    "env_step_s": timed.step_time, "env_steps": timed.steps,
                    "env_step_us": 1e6 * timed.step_time / max(timed.steps, 1),
                    "torch_threads": torch.get_num_threads()}}
