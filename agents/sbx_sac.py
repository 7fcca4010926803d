"""The SBX (Stable-Baselines-Jax) backend of the SAC agents, ``algo="sbx"``: SBX's SAC for pure SAC,
and the residual SAC with the same three departures as the torch one (``agents.sac``).

SBX is the SB3 team's JAX port with the same API: the same rollout loop, replay buffer, callbacks,
``save``/``load`` and ``save_replay_buffer``; only the networks and the gradient step (one jitted
function, ``gradient_steps`` updates in one ``fori_loop``) are JAX. Install it with the extra
``pip install -e ".[jax]"``.

Threads: XLA's CPU backend uses every core by default. Like ``torch_threads = 1`` for torch, this
module asks for one thread per process (``XLA_FLAGS``), unless the flags are already set or JAX is
already imported; set ``XLA_FLAGS`` yourself before importing to choose otherwise.
"""

from __future__ import annotations

import os
import sys
from typing import Any

ONE_THREAD_FLAGS = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
if "jax" not in sys.modules and "XLA_FLAGS" not in os.environ:
    os.environ["XLA_FLAGS"] = ONE_THREAD_FLAGS

try:
    import jax
    import jax.numpy as jnp
    import sbx
    from sbx.sac.policies import SACPolicy
except ImportError as e:  # the extra is not installed
    raise ImportError(f"algo = 'sbx' needs SBX (Stable-Baselines-Jax): pip install -e \".[jax]\" "
                      f"({e})") from None

from agents.hyperparams import ResidualSACConfig  # noqa: E402 (after XLA_FLAGS is set)
from agents.residual_departures import ResidualDepartures  # noqa: E402


@jax.jit
def _split_and_sample(actor_state: Any, observations: jax.Array, key: jax.Array
                      ) -> tuple[jax.Array, jax.Array, jax.Array]:
    # SACPolicy.reset_noise then sample_action, as one compiled call
    key, noise_key = jax.random.split(key, 2)
    dist = actor_state.apply_fn(actor_state.params, observations)
    return dist.sample(seed=noise_key), key, noise_key


class OneCallSACPolicy(SACPolicy):
    """SBX's SAC policy whose stochastic action (a key split, then a sample) is one jitted call
    instead of an eager ``jax.random.split`` and a jitted sample: the same keys and actions bit for
    bit, at a third of the time per environment step (1.5 ms of SBX's 5 ms on this machine)."""

    def _predict(self, observation: Any, deterministic: bool = False) -> Any:  # type: ignore[override]
        if deterministic or self.use_sde:
            return super()._predict(observation, deterministic=deterministic)
        action, self.key, self.noise_key = _split_and_sample(self.actor_state, observation, self.key)
        return action


class PlainSBX(sbx.SAC):
    """SBX's SAC (pure SAC, agent "sac") with the one-call action sampling."""

    policy_aliases = {**sbx.SAC.policy_aliases, "MlpPolicy": OneCallSACPolicy}


def zero_mean_head(model: sbx.SAC) -> None:
    """Zero the actor's mean layer so that the deterministic action is exactly tanh(0) = 0.

    SBX's SquashedGaussianActor names its layers Dense_0 ... Dense_{n-1} (the hidden layers of
    ``net_arch``), Dense_n (the mean) and Dense_{n+1} (the log std)."""
    state = model.policy.actor_state
    n = len(model.policy.net_arch_pi)
    layers = dict(state.params["params"])
    mean, log_std = f"Dense_{n}", f"Dense_{n + 1}"
    if mean not in layers or log_std not in layers or len(layers) != n + 2:
        raise RuntimeError(f"SBX's actor layout changed: layers {sorted(layers)} for net_arch of {n}")
    layers[mean] = {k: jnp.zeros_like(v) for k, v in layers[mean].items()}
    model.policy.actor_state = state.replace(params={**state.params, "params": layers})


class ResidualSBX(ResidualDepartures, PlainSBX):
    """The residual SAC on SBX: the mean head at zero, the warm-up around the base controller and
    the actor's delay, exactly as ``agents.sac.ResidualSAC`` does them on torch."""

    def __init__(self, *args: Any, warmup_noise: float = ResidualSACConfig.warmup_noise,
                 actor_delay: int = ResidualSACConfig.actor_delay, **kwargs: Any) -> None:
        self._set_departures(warmup_noise, actor_delay)
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        # ``load`` restores the saved policy before this runs: only a new policy is zeroed
        fresh = getattr(self, "policy", None) is None
        super()._setup_model()
        if fresh:
            zero_mean_head(self)

    def _update_learning_rate(self, optimizers: Any, learning_rate: float,  # type: ignore[override]
                              name: str = "learning_rate") -> None:
        if name == "learning_rate_actor" and self.actor_frozen():
            learning_rate = 0.0  # Adam's step scaled by 0: the actor's parameters stay bit for bit
        super()._update_learning_rate(optimizers, learning_rate, name)


def sbx_classes() -> tuple[type[PlainSBX], type[ResidualSBX]]:
    """(pure SAC, residual SAC) on SBX."""
    return PlainSBX, ResidualSBX
