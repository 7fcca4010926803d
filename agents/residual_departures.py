"""What the residual SAC agents change in SAC, independent of the backend: a mixin that both
``agents.sac.ResidualSAC`` (torch) and ``agents.sbx_sac.ResidualSBX`` (JAX) place before their
backend's SAC class. A module of its own, so that neither backend's module imports the other's."""

from __future__ import annotations

from typing import Any

import numpy as np


class ResidualDepartures:
    """The residual agents' departures from SAC that do not depend on the backend (a mixin placed
    before the backend's SAC class): the warm-up around the base controller and the actor's delay."""

    warmup_noise: float
    actor_delay: int
    num_timesteps: int
    learning_starts: int

    def _set_departures(self, warmup_noise: float, actor_delay: int) -> None:
        self.warmup_noise = float(warmup_noise)
        self.actor_delay = int(actor_delay)

    def actor_frozen(self) -> bool:
        """Whether the actor's learning rate is 0 at an update made now."""
        return self.num_timesteps < self.learning_starts + self.actor_delay

    def _sample_action(self, learning_starts: int, action_noise: Any = None, n_envs: int = 1):
        if self.num_timesteps < learning_starts:
            # numpy's global generator: the one SB3's set_random_seed(seed) seeds
            noise = np.random.randn(n_envs, *self.action_space.shape)  # noqa: NPY002
            a = np.clip(self.warmup_noise * noise, -1.0, 1.0)
            a = a.astype(np.float32)
            return a, self.policy.scale_action(a)
        return super()._sample_action(learning_starts, action_noise, n_envs)  # type: ignore[misc]
