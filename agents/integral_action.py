"""A scripted integral loop around the base controller: the classical anchor for the learned
residuals on one-shot conditions (ILC's counterpart where no trajectory repeats).

It acts on the residual env's reference channel through the same observation a learned residual
sees with ``error_mean_s`` = tau > 0 (:class:`agents.residual.ResidualEnv`): its action is

    a = clip(-k m, -1, 1),    m = the ``"error_mean"`` feature,

the leaky mean over tau of symlog(e_meas / error_scale). For errors within a few error scales symlog is
about linear, so the base controller tracks yd + d with d about -(k D / (tau e_s)) times the leaky
integral of e_meas [m s], passed through the channel's filter (D = the correction's amplitude [m],
e_s = the error scale [m]): an integral gain of K = k D / (tau e_s) [1/s]. The leak (tau) and the
symlog bound the wind-up after a large start error; the clip and the channel's band keep yd + d
inside the bounds as for any action.

The policy is memoryless on the env's observation: a learned residual with the same observation
could represent it exactly (one input, one slope), which makes it the reference for what
learning adds. ``experiments.integral_loop`` chooses k on draws of the training family and reports it
on the frozen suites.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hydro_env.validation import check_range

# the residual env's error-history feature this loop reads (agents.residual imports the name from here:
# the learned side builds on the scripted loop, never the other way round)
ERROR_MEAN_FIELD = "error_mean"


def integral_action(gain: float, m: float) -> float:
    """The loop's law: a = clip(-gain m, -1, 1) for the feature value m (also the prior of
    ``ResidualEnv(integral_prior_gain=...)``)."""
    return min(max(-gain * m, -1.0), 1.0)


@dataclass(frozen=True)
class IntegralLoop:
    """a = clip(-gain m) on a ResidualEnv that has the error-history feature (see the module
    docstring); ``gain`` k is dimensionless (action per unit of the feature)."""

    gain: float

    def __post_init__(self) -> None:
        check_range("gain", self.gain, 0.0, 1e4)

    def policy(self, env: Any):
        """``act(obs) -> action`` for ``env`` (a ``ResidualEnv``, anything with its ``observation_fields``);
        refused (ValueError) on an env without the feature."""
        if ERROR_MEAN_FIELD not in env.observation_fields:
            raise ValueError(f"IntegralLoop needs the residual env's {ERROR_MEAN_FIELD!r} feature: build "
                             "the env with error_mean_s > 0 (its observation fields are "
                             f"{env.observation_fields!r})")
        slot = env.observation_fields.index(ERROR_MEAN_FIELD)
        gain = self.gain

        def act(obs: np.ndarray) -> np.ndarray:
            return np.array([integral_action(gain, float(obs[slot]))], dtype=np.float32)

        return act
