"""A test helper: a residual environment played on a fixed action sequence."""

from __future__ import annotations

import gymnasium as gym
import numpy as np


def play(env: gym.Env, actions: np.ndarray, seed: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Each agent step's periods (``env.last_block``, stacked) and the observations, from a reset with
    ``seed``, the actions given as float32, until the episode ends or the actions do."""
    obs, _ = env.reset(seed=seed)
    blocks, observations = [], [obs]
    for a in actions:
        obs, _, terminated, truncated, _ = env.step(np.array([a], dtype=np.float32))
        blocks.append(env.last_block.copy())
        observations.append(obs)
        if terminated or truncated:
            break
    return np.concatenate(blocks), np.array(observations)
