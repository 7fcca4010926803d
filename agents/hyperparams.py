"""All learning hyperparameters in one place (SAC from Stable-Baselines3).

Sized so that the full benchmark (2 scenarios x 3 learned agents x 5 seeds) fits in 90 minutes of
wall time on a 2-core machine: small networks, one gradient step per agent step, decisions every
10 ms. ``residual_*`` apply to the two C1-residual agents, ``pure_*`` to SAC without a base.
"""

from __future__ import annotations

from typing import Any

AGENT_PERIOD_S = 0.01          # decision period; C1 and the plant still run at 1 ms
TORCH_THREADS = 1              # one thread per training process (two run side by side)

SAC_COMMON: dict[str, Any] = {
    "learning_rate": 3e-4,
    "buffer_size": 200_000,
    "batch_size": 256,
    "tau": 0.005,
    "gamma": 0.98,             # horizon ~ 50 decisions = 0.5 s, one reference half-period
    "train_freq": 1,
    "gradient_steps": 1,
    "ent_coef": "auto",
    "policy_kwargs": {"net_arch": [64, 64]},
}

RESIDUAL: dict[str, Any] = {
    **SAC_COMMON,
    "learning_starts": 1_000,  # warm-up: the base controller alone (a = 0) fills the buffer
    "target_entropy": -3.0,    # below SB3's -dim(A) = -1: less exploration noise on top of C1
}
RESIDUAL_ACTOR_DELAY = 2_000    # critic-only updates after the warm-up, before the actor moves
RESIDUAL_WARMUP_NOISE = 0.1     # std of the Gaussian residual tried during the warm-up

PURE: dict[str, Any] = {
    **SAC_COMMON,
    "learning_starts": 1_000,  # uniform random actions first, as SB3 does
}

# residual authority: voltage channel = factor x C1's mean |u| in the scenario (measured);
# reference channel = this many error scales (0.3 mm in example3), filtered at 2 Hz: with 1 mm at
# 5 Hz, random corrections excite C1 into its sampled-data chatter (Az 6.7e-3 m in example3 against
# 3.8e-5 m at 0.3 mm and 2 Hz, with uniform random actions: python -m experiments.probe_residual)
VOLTAGE_AUTHORITY_FACTOR = 1.0
REFERENCE_AMPLITUDE_ERROR_SCALES = 3.0
REFERENCE_FILTER_HZ = 2.0


def hyperparameters() -> dict[str, Any]:
    """Everything above, for the configuration files written beside each model."""
    return {"agent_period_s": AGENT_PERIOD_S, "torch_threads": TORCH_THREADS, "residual": RESIDUAL,
            "residual_actor_delay": RESIDUAL_ACTOR_DELAY,
            "residual_warmup_noise": RESIDUAL_WARMUP_NOISE, "pure": PURE,
            "voltage_authority_factor": VOLTAGE_AUTHORITY_FACTOR,
            "reference_amplitude_error_scales": REFERENCE_AMPLITUDE_ERROR_SCALES,
            "reference_filter_hz": REFERENCE_FILTER_HZ}
