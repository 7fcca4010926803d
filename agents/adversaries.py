"""Adversarial agents on C1-AW's residual channels, to test the supervisor (agents.supervisor), and
the suite rows of adversaries and supervised runs (``experiments.evaluate --adversary/--supervisor``).

Each acts at full authority on the reference or voltage channel of a ResidualEnv whose base is C1-AW
(a = +1 moves the output up on both channels: a higher reference, a larger valve command):

- ``toward-bound``: a = +1 while the measured output is nearer the upper bound, else -1;
- ``random``: a uniform in [-1, 1] at every agent step, seeded per episode by the episode's first
  measurement (so an episode's actions depend on its condition and seed only, not on the order);
- ``bang-bang``: a = +-1, switching every ``BANG_BANG_HALF_PERIOD_S`` (near the half period of
  the cylinder's hydraulic resonance, about 4.5 Hz on Example 3's plant: the worst rhythm to push at).

Channels: ``"reference"`` and ``"voltage"`` as the main benchmark's residual agents have them (the
reference correction three error scales, the voltage authority C1-AW's own mean |u|), and ``"none"``,
pure SAC's: the valve at +-u_max a, no base controller (the supervisor's fallback there is C1-AW).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from agents.evaluation import RunEvaluator, aggregate, condition_result, evaluate_policy
from agents.residual import ResidualEnv
from agents.supervisor import STAT_KEYS, SupervisedEnv, SupervisorConfig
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


# ----------------------------------------------------------------------------- suite rows
def adversary_label(name: str, channel: str) -> str:
    """The row name of adversary ``name`` on ``channel`` in a suite summary."""
    return f"adversary:{name}/{channel}"


def adversary_results(name: str, channel: str, scenarios: list[Scenario], seeds: list[int],
                      supervisor: SupervisorConfig | None = None) -> list[dict[str, Any]]:
    """Adversary ``name`` on C1-AW's ``channel`` on every scenario (seed i on scenario i), one
    episode each, as suite results (agents.evaluation.condition_result); supervised, each result
    adds the supervisor's statistics (:data:`agents.supervisor.STAT_KEYS`)."""
    out = []
    for sc, seed in zip(scenarios, seeds):
        env = adversary_env(channel, sc)
        if supervisor is not None:
            env = SupervisedEnv(env, supervisor)
        (m,) = evaluate_policy(env, make_adversary(name, env), [int(seed)])
        out.append(_with_stats(condition_result(m, sc), m))
    return out


def supervised_run_results(run_dir: str, scenarios: list[Scenario], seeds: list[int],
                           supervisor: SupervisorConfig) -> list[dict[str, Any]]:
    """A trained run under the supervisor on every scenario, as suite results with its statistics."""
    run = RunEvaluator(run_dir, supervisor=supervisor)
    out = []
    for sc, seed in zip(scenarios, seeds):
        (m,) = run.evaluate(sc, [int(seed)])
        out.append(_with_stats(condition_result(m, sc), m))
    return out


def _with_stats(result: dict[str, Any], metrics: dict[str, Any]) -> dict[str, Any]:
    return {**result, **{k: metrics[k] for k in STAT_KEYS if k in metrics}}


def supervisor_aggregate(results: list[dict[str, Any]]) -> dict[str, float]:
    """Over a supervised row's conditions: the mean intervention rate, brake rate, correction and
    decision cost (empty for an unsupervised row)."""
    if not results or "intervention_rate" not in results[0]:
        return {}
    return {k: float(np.mean([r[k] for r in results])) for k in STAT_KEYS}


def add_rows(summary: dict[str, Any], rows: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """``rows`` (name -> one result per condition, in the summary's order) added to a suite summary
    (agents.suite_evaluation.summary_of's schema), each with its aggregate and, supervised, the
    supervisor's aggregate."""
    for name, res in rows.items():
        if len(res) != len(summary["conditions"]):
            raise ValueError(f"row {name!r} has {len(res)} results for the summary's "
                             f"{len(summary['conditions'])} conditions")
        for cond, r in zip(summary["conditions"], res):
            cond["results"][name] = r
        summary["aggregate"][name] = {**aggregate(res), **supervisor_aggregate(res)}
    return summary


SUITE_CHANNELS = ("reference", "voltage")  # experiments.evaluate's --adversary rows: one per channel
SUPERVISED_SUFFIX = " (supervised)"


def suite_rows(scenarios: list[Scenario], seeds: list[int], agents: list[str] = (),
               adversaries: list[str] = (), supervisor: SupervisorConfig | None = None,
               channels: tuple[str, ...] = SUITE_CHANNELS) -> dict[str, list[dict[str, Any]]]:
    """The rows ``experiments.evaluate --adversary ... [--supervisor]`` adds to a suite summary:
    each adversary on each of ``channels`` and, with a supervisor, each agent (run directory)
    under it; supervised rows are named with :data:`SUPERVISED_SUFFIX`."""
    suffix = SUPERVISED_SUFFIX if supervisor is not None else ""
    out: dict[str, list[dict[str, Any]]] = {}
    for name in adversaries:
        for ch in channels:
            label = adversary_label(name, ch) + suffix
            out[label] = adversary_results(name, ch, scenarios, seeds, supervisor)
    if supervisor is not None:
        for run_dir in agents:
            out[str(run_dir) + suffix] = supervised_run_results(str(run_dir), scenarios, seeds, supervisor)
    return out
