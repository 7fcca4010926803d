"""A learned residual deployed at a fraction K of the authority it trained with (issue 33).

Off its training plants a residual agent can fall into saturated limit cycles of its own, whose size
its authority sets (docs/beyond-the-loop.md, "How much of the tail is chance, and a residual of less
authority"). :class:`ScaledEnv` multiplies the agent's action by K in (0, 1] before the residual
environment takes it: on the integral loop the action applied is then clip(K s a + loop), s the
residual's trained authority. Nothing is retrained; the agent's observation holds the scaled action
as its previous action, as under the reference-envelope guard, whose weight scales the same way
(compose them: ``GuardedEnv(ScaledEnv(env, K), envelope)`` gives w K a).

K = 1 passes the agent's very action objects: bit for bit the unscaled agent. A malformed or
non-finite action passes as it came, for the env beneath (or the safety supervisor) to refuse or
replace, as without the wrapper.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from agents.residual import ResidualWrapper, scaled_action
from hydro_env.validation import check_range


def check_scale(scale: float) -> float:
    """The residual's share K of its trained authority, in (0, 1]."""
    return check_range("scale", scale, 0.0, 1.0, low_open=True)


class ScaledEnv(ResidualWrapper):
    """A residual environment (or a wrapper of one) whose agent's action is multiplied by ``scale``."""

    def __init__(self, env: gym.Env, scale: float) -> None:
        super().__init__(env)
        self.scale = check_scale(scale)

    def step(self, action: Any):
        if self.scale < 1.0:
            action = scaled_action(action, self.scale)
        return self.env.step(action)
