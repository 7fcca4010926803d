"""SAC agents: a residual SAC whose untrained deterministic policy is exactly the base controller,
and plain SAC. Built on Stable-Baselines3.

ResidualSAC differs from SB3's SAC in three documented ways:
- the actor's mean layer starts at zero, so the deterministic action is tanh(0) = 0 (C1 exactly);
- during ``learning_starts`` it acts with a = N(0, warmup_noise) around the base controller instead
  of uniform random actions (which would swamp C1 with full-authority noise);
- for ``actor_delay`` steps after that the actor's learning rate is 0: the critic is trained on
  base-controller data before the policy moves.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC

from agents import hyperparams as hp


def zero_last_layer(model: SAC) -> None:
    """Zero the actor's mean head so that the deterministic action is exactly 0."""
    with torch.no_grad():
        model.actor.mu.weight.zero_()
        model.actor.mu.bias.zero_()


class ResidualSAC(SAC):
    def __init__(self, *args: Any, warmup_noise: float = hp.RESIDUAL_WARMUP_NOISE,
                 actor_delay: int = hp.RESIDUAL_ACTOR_DELAY, **kwargs: Any) -> None:
        self.warmup_noise = float(warmup_noise)
        self.actor_delay = int(actor_delay)
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        zero_last_layer(self)

    def _sample_action(self, learning_starts: int, action_noise: Any = None, n_envs: int = 1):
        if self.num_timesteps < learning_starts:
            # numpy's global generator: the one SB3's set_random_seed(seed) seeds
            noise = np.random.randn(n_envs, *self.action_space.shape)  # noqa: NPY002
            a = np.clip(self.warmup_noise * noise, -1.0, 1.0)
            a = a.astype(np.float32)
            return a, self.policy.scale_action(a)
        return super()._sample_action(learning_starts, action_noise, n_envs)

    def _update_learning_rate(self, optimizers: Any) -> None:
        super()._update_learning_rate(optimizers)
        if self.num_timesteps < self.learning_starts + self.actor_delay:
            for group in self.actor.optimizer.param_groups:
                group["lr"] = 0.0


def make_agent(kind: str, env: gym.Env, seed: int, tensorboard_log: str | None = None,
               verbose: int = 0) -> SAC:
    """``kind`` in {"sac-residual", "sac-residual-ref", "sac"}; hyperparameters from hyperparams."""
    torch.set_num_threads(hp.TORCH_THREADS)
    if kind in ("sac-residual", "sac-residual-ref"):
        return ResidualSAC("MlpPolicy", env, seed=seed, verbose=verbose,
                           tensorboard_log=tensorboard_log, **hp.RESIDUAL)
    if kind == "sac":
        return SAC("MlpPolicy", env, seed=seed, verbose=verbose, tensorboard_log=tensorboard_log,
                   **hp.PURE)
    raise ValueError(f"agent = {kind!r} is not one of the accepted values: "
                     "['sac-residual', 'sac-residual-ref', 'sac']")
