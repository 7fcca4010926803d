"""Adversarial agents on C1-AW's residual channels, to test the supervisor (agents.supervisor).

Each acts at full authority on the reference or voltage channel of a ResidualEnv whose base is C1-AW
(a = +1 moves the output up on both channels: a higher reference, a larger valve command):

- ``toward-bound``: a = +1 while the measured output is nearer the upper bound, else -1;
- ``random``: a uniform in [-1, 1] at every agent step, seeded per episode by the episode's first
  measurement (so an episode's actions depend on its condition and seed only, not on the order);
- ``bang-bang``: a = +-1, switching every ``BANG_BANG_HALF_PERIOD_S`` (near the half period of
  the cylinder's hydraulic resonance, about 4.5 Hz on Example 3's plant: the worst rhythm to push at).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable

import gymnasium as gym
import numpy as np

from agents.residual import ResidualEnv
from hydro_env.measurement import M_F1, M_F2, M_Y
from hydro_env.scenario import Scenario
from hydro_env.validation import check_choice

ADVERSARIES = ("toward-bound", "random", "bang-bang")
ADVERSARY_CHANNELS = ("reference", "voltage", "none")
BANG_BANG_HALF_PERIOD_S = 0.1
# the residual channels' settings of the main benchmark's agents (results/generalization)
REFERENCE_FILTER_HZ = 5.0
OBSERVATION = "deployable"


def adversary_env(channel: str, scenario: str | Scenario) -> ResidualEnv:
    """C1-AW with a residual on ``channel`` ("reference" or "voltage") on ``scenario``: the reference
    channel's amplitude is the default three error scales, filtered at 5 Hz; the voltage channel's
    authority is C1-AW's own mean |u| on the scenario (ResidualEnv's "auto")."""
    check_choice("channel", channel, ADVERSARY_CHANNELS)
    env = gym.make("HydroServo-v0", scenario=scenario, observation=OBSERVATION)
    return ResidualEnv(env, channel=channel, base_controller="C1-AW", ref_filter_hz=REFERENCE_FILTER_HZ)


def make_adversary(name: str, env: gym.Env) -> Callable[[np.ndarray], np.ndarray]:
    """The policy ``act(obs) -> action`` of adversary ``name`` on ``env`` (a ResidualEnv, possibly
    wrapped): it reads the env's measurement, as a deployed agent's sensors would."""
    check_choice("adversary", name, ADVERSARIES)
    base = env.unwrapped
    if not hasattr(base, "measurement"):
        raise TypeError(f"an adversary acts on HydroServo-v0, got {type(base).__name__}")
    rng: list[np.random.Generator] = [np.random.default_rng(0)]

    def toward_bound(obs: np.ndarray) -> np.ndarray:
        m = base.measurement
        return np.ones(1) if m[M_F2] - m[M_Y] < m[M_Y] + m[M_F1] else -np.ones(1)

    def random(obs: np.ndarray) -> np.ndarray:
        if base.step_index == 0:  # a new episode: its own stream
            digest = hashlib.sha1(np.ascontiguousarray(base.measurement).tobytes()).digest()
            rng[0] = np.random.default_rng(int.from_bytes(digest[:8], "little"))
        return rng[0].uniform(-1.0, 1.0, size=1)

    def bang_bang(obs: np.ndarray) -> np.ndarray:
        half = int(round(BANG_BANG_HALF_PERIOD_S / base.scenario.control_period))
        return np.ones(1) if (base.step_index // half) % 2 == 0 else -np.ones(1)

    return {"toward-bound": toward_bound, "random": random, "bang-bang": bang_bang}[name]
