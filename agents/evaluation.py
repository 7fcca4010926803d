"""Evaluation of any controller or agent on held-out seeds, with the paper's indices and more.

Per episode, over the scenario's steady window, at every control period (1 ms): Mz, Az, Sz, RMSE
(hydro_env.metrics), whether the bounds were left, control effort (mean |u| and total variation of
u, both over the window) and the fraction of periods at the saturation.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.controller import make_controller
from agents.policy import ScriptedPolicy
from agents.residual import ResidualEnv
from agents.rollout import L_E, L_T, L_U, rollout
from agents.statistics import cvar, iqm
from hydro_env.core import STATUS_OK
from hydro_env.metrics import INDEX_KEYS as INDEX_KEYS  # re-exported: the keys are defined there
from hydro_env.metrics import (
    MEAN_ABS_U,
    SATURATION_FRACTION,
    TRACKING_KEYS,
    VIOLATED,
    control_effort,
    tracking_indices,
)
from hydro_env.reference import reference_grid, reference_kind, reference_to_dict
from hydro_env.scenario import Scenario
from hydro_env.scenarios import make_scenario


def episode_metrics(t: np.ndarray, e: np.ndarray, u: np.ndarray, sc: Scenario,
                    violated: bool) -> dict[str, Any]:
    t0, t1 = sc.steady_window
    sel = (t >= t0 - 1e-12) & (t <= t1 + 1e-12)
    if not np.any(sel):  # the episode ended before the window: judge what there is
        sel = np.ones_like(t, dtype=bool)
        t0, t1 = float(t[0]), float(t[-1])
    ind = tracking_indices(t[sel], e[sel], (t0, t1))
    ind.update(control_effort(u[sel], sc.u_max))
    ind[VIOLATED] = bool(violated)
    return ind


def evaluate_scripted(name: str, scenario: str | Scenario, seeds: list[int],
                      **env_kwargs: Any) -> tuple[list[dict[str, Any]], dict[str, np.ndarray]]:
    """A scripted controller as a policy on HydroServo-v0, one episode per seed.

    Returns the metrics per seed and the traces (t, e, u) of the first seed.
    """
    env = gym.make("HydroServo-v0", scenario=scenario, **env_kwargs)
    policy = ScriptedPolicy(name, env)
    results, first = [], {}
    for i, seed in enumerate(seeds):
        obs, _ = env.reset(seed=seed)
        policy.reset()
        ts, es, us = [], [], []
        while True:
            action, _ = policy.predict(obs)
            obs, _, terminated, truncated, info = env.step(action)
            ts.append(info["t"])
            es.append(info["error"])
            us.append(info["u"])
            if terminated or truncated:
                break
        t, e, u = np.array(ts), np.array(es), np.array(us)
        results.append(episode_metrics(t, e, u, env.unwrapped.scenario, terminated))
        if i == 0:
            first = {"t": t, "e": e, "u": u}
    env.close()
    return results, first


def evaluate_residual(env: ResidualEnv, act: Callable[[np.ndarray], np.ndarray] | None,
                      seeds: list[int], with_reward: bool = False
                      ) -> tuple[list[dict[str, Any]], dict[str, np.ndarray]]:
    """An agent (``act(obs) -> action``; None = zero action, i.e. C1) on a ResidualEnv (on a family
    env, each seed's episode is judged on its own draw). ``with_reward`` adds ``mean_reward``, the
    env's reward averaged over the agent steps (what SAC maximises, undiscounted)."""
    results, first = [], {}
    for i, seed in enumerate(seeds):
        obs, _ = env.reset(seed=seed)
        sc = env.base_env.scenario
        dt = sc.control_period
        es, us, rewards = [], [], []
        while True:
            action = np.zeros(1, dtype=np.float32) if act is None else act(obs)
            obs, reward, terminated, truncated, info = env.step(action)
            rewards.append(reward)
            es.append(env.last_block[:, 0].copy())
            us.append(env.last_block[:, 1].copy())
            if terminated or truncated:
                break
        e, u = np.concatenate(es), np.concatenate(us)
        t = dt * np.arange(1, e.size + 1)
        results.append(episode_metrics(t, e, u, sc, terminated))
        if with_reward:
            results[-1]["mean_reward"] = float(np.mean(rewards))
        if i == 0:
            first = {"t": t, "e": e, "u": u}
    return results, first


def sb3_actor(model: Any) -> Callable[[np.ndarray], np.ndarray]:
    def act(obs: np.ndarray) -> np.ndarray:
        a, _ = model.predict(obs, deterministic=True)
        return a

    return act


# what a run's observation, reward and action mean depends on: a scenario must agree with the run's
# own on each (name, read from a Scenario, unit)
SERVED_FIELDS: tuple[tuple[str, Callable[[Scenario], float], str], ...] = (
    ("error_scale", lambda sc: sc.error_scale, "m"),
    ("y_scale", lambda sc: sc.y_scale, "m"),
    ("u_max", lambda sc: sc.u_max, "V"),
    ("supply_pressure", lambda sc: sc.true_plant.supply_pressure, "Pa"),
    ("return_pressure", lambda sc: sc.true_plant.return_pressure, "Pa"),
)


def check_servable(run_scenario: Scenario, scenario: Scenario, agent_period_s: float, run: str) -> None:
    """Raise ValueError unless a run trained on ``run_scenario`` can act on ``scenario``: the same
    observation scales, saturation and pressures, and a control period that divides its agent
    period. The message names the value, the run's value and why it matters."""
    for name, get, unit in SERVED_FIELDS:
        want, got = get(run_scenario), get(scenario)
        if not math.isclose(want, got, rel_tol=1e-12):
            raise ValueError(f"run {run} cannot serve scenario {scenario.name!r}: its {name} = {got!r} "
                             f"{unit} differs from the run's {want!r} {unit} (the observation, reward and "
                             "action are scaled by it)")
    ratio = agent_period_s / scenario.control_period
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        raise ValueError(f"run {run} cannot serve scenario {scenario.name!r}: its control period "
                         f"{scenario.control_period!r} s does not divide the run's agent period "
                         f"{agent_period_s!r} s")


class RunEvaluator:
    """A committed training run, loaded once, evaluated on any scenario it can serve.

    For each scenario the run's environment is rebuilt from its ``config.json``: its channel, base
    controller, observation layout, agent period and the voltage authority [V] and reference
    amplitude [m] it recorded (not measured again on the new scenario). A scenario the run cannot
    serve (:func:`check_servable`) raises ValueError. ``model_file`` (inside the run folder) picks
    the model; by default it is the run's agent: ``selected_model.zip`` where the run chose a
    checkpoint (agents.selection), else its final ``model.zip``.
    """

    def __init__(self, run_dir: str | os.PathLike, model_file: str | None = None) -> None:
        from agents.selection import run_model_file
        from agents.training import load_run

        self.run_dir = Path(run_dir)
        self.model_file = run_model_file(self.run_dir) if model_file is None else model_file
        self.model, self.config = load_run(self.run_dir, model_file=self.model_file)
        cfg = self.config
        if cfg.family is not None:
            from hydro_env.families import get_family

            self.trained_on = get_family(cfg.family).base_scenario
        else:
            self.trained_on = make_scenario(cfg.scenario, **cfg.scenario_overrides)
        self.act = sb3_actor(self.model)

    def env(self, scenario: str | Scenario) -> ResidualEnv:
        """The run's residual environment on ``scenario``, checked against the run."""
        from agents.training import check_compatible, residual_env

        cfg = self.config
        sc = make_scenario(scenario)
        check_servable(self.trained_on, sc, cfg.agent_period_s, str(self.run_dir))
        env = residual_env(cfg.agent, sc, cfg.hyperparameters,
                           authority_V=cfg.authority_V if cfg.channel == "voltage" else None,
                           ref_amplitude=cfg.ref_amplitude_m)
        check_compatible(cfg, env, allow_scenario_mismatch=True)
        return env

    def evaluate(self, scenario: str | Scenario, seeds: list[int]) -> list[dict[str, Any]]:
        """One deterministic episode per seed: the metrics of :func:`episode_metrics` (``Az``,
        ``Mz``, ``Sz``, ``RMSE``, ``violated``, control effort) plus ``ended_early`` (the episode
        stopped before the scenario's duration)."""
        env = self.env(scenario)
        try:
            return evaluate_policy(env, self.act, seeds)
        finally:
            env.close()


def evaluate_policy(env: ResidualEnv, act: Callable[[np.ndarray], np.ndarray] | None,
                    seeds: list[int]) -> list[dict[str, Any]]:
    """One deterministic episode of ``act`` (None: the base controller alone) on ``env`` per seed:
    the metrics of :func:`episode_metrics` plus ``ended_early`` (the episode stopped before the
    scenario's duration)."""
    out = []
    for seed in seeds:
        (metrics,), _ = evaluate_residual(env, act, [int(seed)])
        sc = env.base_env.scenario
        metrics["ended_early"] = bool(env.base_env.time < sc.duration - 0.5 * sc.control_period)
        out.append(metrics)
    return out


def evaluate_run(run_dir: str | os.PathLike, scenario: str | Scenario, seeds: list[int],
                 model_file: str | None = None) -> list[dict[str, Any]]:
    """A committed training run on ``scenario``, one episode per seed (:class:`RunEvaluator`; its
    agent by default, or ``model_file``): per-seed metrics with at least ``Az``, ``Mz``,
    ``violated`` and ``ended_early``."""
    return RunEvaluator(run_dir, model_file).evaluate(scenario, seeds)


# ----------------------------------------------------------------------------- suite results
# The schema of one condition's result in a suite summary (agents.suite_evaluation). It lives here,
# below the suite runner, so that the public evaluate() (further down) and the runner share it.
FAIL_REFERENCE_FRACTION = 0.25
FAIL_ERROR_SCALES = 10.0
RESULT_KEYS = (*TRACKING_KEYS, VIOLATED, "failed", MEAN_ABS_U, SATURATION_FRACTION)
AGGREGATE_KEYS = ("median_Az", "iqm_Az", "mean_Az", "cvar10_Az", "failure_rate", "violation_rate")


def reference_peak(sc: Scenario) -> float:
    """max |yd| [m] over the steady window, at the control-period samples."""
    t0, t1 = sc.steady_window
    ts = np.arange(round(t0 / sc.control_period), round(t1 / sc.control_period) + 1) * sc.control_period
    out = np.empty((ts.size, 3))
    reference_grid(sc.reference.to_array(), ts, out)
    return float(np.max(np.abs(out[:, 0])))


def is_failed(metrics: dict[str, Any], status: int, sc: Scenario) -> bool:
    """Violated, or a numerical failure (``status`` not OK, Az not finite), or the tracking was lost:
    Az above ``FAIL_REFERENCE_FRACTION`` of the reference's peak |yd| over the window and above
    ``FAIL_ERROR_SCALES`` error scales."""
    az = metrics["Az"]
    lost = az > max(FAIL_REFERENCE_FRACTION * reference_peak(sc), FAIL_ERROR_SCALES * sc.error_scale)
    return bool(status != STATUS_OK or not math.isfinite(az) or lost)


def suite_result(metrics: dict[str, Any], status: int, sc: Scenario) -> dict[str, Any]:
    """An episode's metrics as a suite result: the RESULT_KEYS, with ``failed`` judged."""
    m = dict(metrics, violated=bool(metrics["violated"]), failed=is_failed(metrics, status, sc))
    return {k: m[k] for k in RESULT_KEYS}


def scripted_result(name: str, sc: Scenario, seed: int) -> dict[str, Any]:
    """One episode of scripted controller ``name`` on ``sc`` by the compiled rollout."""
    tr = rollout(make_controller(name, sc), sc, seed=seed)
    n = tr.n_steps
    # the policy's view: after step k+1, info["t"] = (k+1) dt, info["error"], and the u applied in it
    t, e, u = tr.log[1:n + 1, L_T], tr.log[1:n + 1, L_E], tr.log[:n, L_U]
    return suite_result(episode_metrics(t, e, u, sc, tr.violated), tr.status, sc)


def condition_result(metrics: dict[str, Any], sc: Scenario) -> dict[str, Any]:
    """An agent's episode (:meth:`RunEvaluator.evaluate`, :func:`evaluate_policy`) as a suite result."""
    status = STATUS_OK
    if metrics["violated"]:
        status = 2
    elif metrics["ended_early"]:
        status = 1  # ended early without a violation: a numerical failure
    return suite_result(metrics, status, sc)


def scenario_record(sc: Scenario, condition: dict[str, Any]) -> dict[str, Any]:
    """The condition's scenario as JSON: family, base, seed, the drawn fields, the reference and
    the coordinates of the envelope maps."""
    draw = condition["draw"]
    ref = sc.reference
    tp = sc.true_plant
    return {"family": draw["family"], "base": draw["base"], "seed": condition["seed"],
            **draw["overrides"], "reference": reference_to_dict(ref),
            "reference_kind": reference_kind(ref), "reference_amplitude": ref.amplitude,
            "reference_omega": ref.omega, "true_flow_gain_ratio": tp.flow_gain / sc.plant.flow_gain,
            "true_coulomb_force": tp.coulomb_force}


def aggregate(results: list[dict[str, Any]]) -> dict[str, float]:
    """Over conditions: median, IQM and mean Az, CVaR10 Az (the mean of the worst 10 %, at least
    one condition), failure and violation rates."""
    az = np.sort(np.array([r["Az"] for r in results], dtype=float))  # sorted: the mean's summation order
    return {"median_Az": float(np.median(az)), "iqm_Az": iqm(az), "mean_Az": float(np.mean(az)),
            "cvar10_Az": cvar(az, 0.1),
            "failure_rate": float(np.mean([r["failed"] for r in results])),
            "violation_rate": float(np.mean([r["violated"] for r in results]))}
