"""Evaluation of any controller or agent on held-out seeds, with the paper's indices and more.

Per episode, over the scenario's steady window, at every control period (1 ms): Mz, Az, Sz, RMSE
(hydro_env.metrics), whether the bounds were left, control effort (mean |u| and total variation of
u, both over the window) and the fraction of periods at the saturation.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.controller import make_controller
from agents.performance_monitor import (
    MONITOR_STAT_KEYS,
    MonitorConfig,
    MonitoredEnv,
    error_level,
    monitor_config,
)
from agents.policy import ScriptedPolicy
from agents.reference_guard import GUARD_STAT_KEYS, GuardConfig, GuardedEnv, guard_config, training_envelope
from agents.residual import ResidualEnv, ResidualWrapper
from agents.residual_scale import ScaledEnv, check_scale
from agents.rollout import L_E, L_T, L_U, rollout
from agents.statistics import cvar, iqm
from agents.supervisor import STAT_KEYS, SupervisedEnv, SupervisorConfig, supervisor_config
from hydro_env.core import STATUS_OK
from hydro_env.metrics import INDEX_KEYS as INDEX_KEYS  # re-exported: the keys are defined there
from hydro_env.metrics import (
    MEAN_ABS_U,
    SATURATION_FRACTION,
    TRACKING_KEYS,
    VIOLATED,
)
from hydro_env.metrics import episode_metrics as episode_metrics  # re-exported
from hydro_env.reference import reference_grid, reference_kind, reference_to_dict
from hydro_env.scenario import Scenario
from hydro_env.scenarios import make_scenario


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
    checkpoint (agents.selection), else its final ``model.zip``. Where the run keeps a model's slim
    policy only (``selected_policy.npz``, ``policy.npz``: agents.policy_file), that is loaded; it acts
    as the full model does, bit for bit. ``supervisor`` runs every episode under the safety supervisor
    (agents.supervisor); ``guard`` under the reference-envelope guard (agents.reference_guard) of the
    run's training family, outside the supervisor; ``monitor`` under the performance monitor
    (agents.performance_monitor), outside both. ``scale`` K in (0, 1] multiplies the agent's action
    (agents.residual_scale: a fraction of its trained authority), inside the guard and outside the
    supervisor.
    """

    def __init__(self, run_dir: str | os.PathLike, model_file: str | None = None,
                 supervisor: bool | SupervisorConfig | None = None,
                 guard: bool | GuardConfig | None = None, monitor: bool | MonitorConfig | None = None,
                 scale: float = 1.0) -> None:
        from agents.training import load_run, run_model_file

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
        self.scale = check_scale(scale)
        # the safety supervisor (agents.supervisor) on every episode: True = its default settings;
        # None = as the run trained (its hyperparameter ``supervisor``)
        if supervisor is None:
            supervisor = cfg.hyperparameters.supervisor
        self.supervisor = supervisor_config(supervisor)
        # the reference-envelope guard (agents.reference_guard), measured on the run's training family
        guard = guard_config(guard)
        if guard is not None and cfg.family is None:
            raise ValueError(f"guard: {self.run_dir} trained on one scenario, not a family; the guard's "
                             "envelope is its training family's")
        self.envelope = None if guard is None else training_envelope(
            cfg.family, dataclasses.replace(guard, period_s=cfg.agent_period_s))
        # the performance monitor (agents.performance_monitor): its level, the error this agent keeps
        # on its training family, is measured here (once per evaluator: config.draws episodes)
        monitor = monitor_config(monitor)
        if monitor is not None and cfg.family is None:
            raise ValueError(f"monitor: {self.run_dir} trained on one scenario, not a family; the monitor's "
                             "level is measured on its training family")
        self.level = None if monitor is None else error_level(
            self.env, self.act, cfg.family, dataclasses.replace(monitor, period_s=cfg.agent_period_s))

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
        if self.supervisor is not None:  # its rows add intervention_rate, mean_correction, step_cost_us
            env = SupervisedEnv(env, self.supervisor)
        if self.scale != 1.0:  # outside the supervisor too, which judges the scaled action
            env = ScaledEnv(env, self.scale)
        if self.envelope is not None:  # outside the supervisor, which then judges the guarded action
            env = GuardedEnv(env, self.envelope)
        if self.level is not None:  # outermost: it reads the agent's own action
            env = MonitoredEnv(env, self.level)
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
        layer = env
        while isinstance(layer, gym.Wrapper):  # the supervisor's, guard's and monitor's episode figures
            if isinstance(layer, ResidualWrapper):
                metrics.update(layer.episode_stats())
            layer = layer.env
        out.append(metrics)
    return out


def evaluate_run(run_dir: str | os.PathLike, scenario: str | Scenario, seeds: list[int],
                 model_file: str | None = None, supervisor: bool | SupervisorConfig | None = None,
                 guard: bool | GuardConfig | None = None, monitor: bool | MonitorConfig | None = None,
                 scale: float = 1.0) -> list[dict[str, Any]]:
    """A committed training run on ``scenario``, one episode per seed (:class:`RunEvaluator`; its
    agent by default, or ``model_file``; a full model that is not kept is replaced by its slim
    policy): per-seed metrics with at least ``Az``, ``Mz``, ``violated`` and ``ended_early``."""
    return RunEvaluator(run_dir, model_file, supervisor=supervisor, guard=guard, monitor=monitor,
                        scale=scale).evaluate(scenario, seeds)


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


# ----------------------------------------------------------------------------- the public API
class PolicyError(ValueError):
    """A policy or suite :func:`evaluate` cannot score; the one-line message names what is wrong."""


@dataclass(frozen=True)
class ResidualAgent:
    """A residual agent with its base: it acts on the residual environment of the learned agent kind
    ``agent`` (``agents.sac.AGENT_KINDS``: its channel) built with ``config`` (its hyperparameters:
    base controller, observation, filter, ...; None: the kind's defaults). Exactly one of
    ``policy`` (``act(obs) -> action``, or an SB3/SBX model) and ``make_policy`` (``env -> act``,
    e.g. ``agents.integral_action.IntegralLoop(k).policy``) is given."""

    policy: Any = None
    make_policy: Callable[[ResidualEnv], Callable[[np.ndarray], np.ndarray]] | None = None
    agent: str = "sac-residual-ref"
    config: Any = None

    def __post_init__(self) -> None:
        if (self.policy is None) == (self.make_policy is None):
            raise PolicyError("ResidualAgent needs exactly one of policy (act(obs) -> action, or a model) "
                              "and make_policy (env -> act)")
        if self.make_policy is not None and not callable(self.make_policy):
            raise PolicyError(f"ResidualAgent.make_policy = {self.make_policy!r} is not callable")


def _supervisor_means(results: list[dict[str, Any]]) -> dict[str, float]:
    """A supervised row's mean supervisor figures over its conditions (none for another row)."""
    if not results or STAT_KEYS[0] not in results[0]:
        return {}
    return {k: float(np.mean([r[k] for r in results])) for k in STAT_KEYS}


class _Timed:
    """``act`` with the wall time [ns] of each call recorded."""

    def __init__(self, act: Callable[[np.ndarray], Any]) -> None:
        self.act = act
        self.ns: list[int] = []

    def __call__(self, obs: np.ndarray) -> Any:
        t0 = time.perf_counter_ns()
        a = self.act(obs)
        self.ns.append(time.perf_counter_ns() - t0)
        return a


def action_cost_us(ns: list[int] | np.ndarray) -> dict[str, float | int]:
    """Median and p99 [µs] of per-action wall times [ns], and how many there were."""
    a = np.asarray(ns, dtype=float) / 1000.0
    if a.size == 0:
        return {"median_us": math.nan, "p99_us": math.nan, "n": 0}
    return {"median_us": float(np.median(a)), "p99_us": float(np.percentile(a, 99)), "n": int(a.size)}


def checked_action(a: Any, shape: tuple[int, ...], where: str) -> np.ndarray:
    """``a`` as a float32 array of the action space's ``shape``; PolicyError when it has another
    size or a non-finite entry (a scalar is taken for a one-element action)."""
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise PolicyError(f"{where}: the action {a!r} is not numeric ({e})") from None
    if arr.shape != shape and not (arr.shape == () and shape == (1,)):
        raise PolicyError(f"{where}: the action has shape {arr.shape}, the action space {shape}")
    if not np.all(np.isfinite(arr)):
        raise PolicyError(f"{where}: the action {arr.tolist()!r} is not finite")
    return arr.reshape(shape).astype(np.float32)


def _checking(act: Callable[[np.ndarray], Any], shape: tuple[int, ...], name: str,
              condition: str) -> Callable[[np.ndarray], np.ndarray]:
    step = [0]

    def checked(obs: np.ndarray) -> np.ndarray:
        step[0] += 1
        return checked_action(act(obs), shape, f"policy {name} on {condition}, action {step[0]}")

    return checked


def _model_act(model: Any) -> Callable[[np.ndarray], np.ndarray]:
    """A deterministic SB3/SBX model (anything with ``predict``) as ``act(obs)``."""
    return sb3_actor(model)


def _check_model_space(model: Any, space: gym.spaces.Space, name: str, layout: str) -> None:
    got = getattr(getattr(model, "observation_space", None), "shape", None)
    if got != space.shape:
        raise PolicyError(f"policy {name}: the model observes shape {got}, HydroServo-v0's {layout!r} "
                          f"observation has {space.shape} (a model for another observation layout; a "
                          "residual agent's model is scored through its run folder)")


def load_model_zip(path: str | os.PathLike) -> Any:
    """A model saved by SB3 or SBX's ``model.save``, loaded by the class that saved it (read from the
    file's recorded policy class); PolicyError for a file that is not one."""
    import json
    import zipfile

    p = Path(path)
    try:
        with zipfile.ZipFile(p) as z:
            data = json.loads(z.read("data"))
    except FileNotFoundError:
        raise PolicyError(f"model file {str(p)!r} does not exist") from None
    except (zipfile.BadZipFile, KeyError, OSError, ValueError) as e:
        raise PolicyError(f"{str(p)!r} is not a saved SB3/SBX model ({type(e).__name__}: {e})") from None
    module = str(data.get("policy_class", {}).get("__module__", ""))
    parts = module.split(".")
    if len(parts) < 3 or parts[0] not in ("stable_baselines3", "sbx"):
        raise PolicyError(f"{str(p)!r}: its policy class comes from {module!r}, not an SB3/SBX algorithm "
                          "(a residual agent's model is scored through its run folder)")
    import importlib

    lib = importlib.import_module(parts[0])
    cls = getattr(lib, parts[1].upper(), None)
    if cls is None:
        raise PolicyError(f"{str(p)!r}: no algorithm {parts[1].upper()!r} in {parts[0]}")
    try:
        return cls.load(p, device="cpu")
    except Exception as e:  # noqa: BLE001 - a damaged file fails in zip, pickle or torch
        raise PolicyError(f"{str(p)!r}: not loadable by {parts[0]}.{cls.__name__} "
                          f"({type(e).__name__}: {e})") from None


def import_callable(spec: str) -> Callable[..., Any]:
    """``"package.module:function"`` -> the function; PolicyError naming what is missing."""
    import importlib

    module, sep, attr = spec.partition(":")
    if not sep or not module or not attr:
        raise PolicyError(f"{spec!r} is not of the form package.module:function")
    try:
        mod = importlib.import_module(module)
    except ImportError as e:
        raise PolicyError(f"{spec!r}: module {module!r} does not import ({e})") from None
    obj: Any = mod
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise PolicyError(f"{spec!r}: module {module!r} has no {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise PolicyError(f"{spec!r}: {attr!r} is not callable")
    return obj


def policy_kind(policy: Any) -> str:
    """What :func:`evaluate` takes ``policy`` for: ``"scripted"`` (a registered controller name),
    ``"run"`` (a run folder), ``"zip"`` (a model file), ``"import"`` (``pkg.module:function``),
    ``"residual"`` (a ResidualAgent), ``"model"`` (an object with ``predict``) or ``"callable"``."""
    from agents.controller import REGISTRY

    if isinstance(policy, ResidualAgent):
        return "residual"
    if isinstance(policy, (str, os.PathLike)):
        s = os.fspath(policy)
        if s in REGISTRY and s != "zero":
            return "scripted"
        if Path(s).is_dir():
            if not (Path(s) / "config.json").is_file():
                raise PolicyError(f"{s!r} is a folder without config.json (not a run folder)")
            return "run"
        if s.endswith(".zip"):
            if not Path(s).is_file():
                raise PolicyError(f"model file {s!r} does not exist")
            return "zip"
        if ":" in s and not Path(s).exists():
            return "import"
        raise PolicyError(f"{s!r} is none of: a registered controller "
                          f"({', '.join(c for c in REGISTRY if c != 'zero')}), a run folder, a model .zip, "
                          "a package.module:function")
    if hasattr(policy, "predict") and hasattr(policy, "observation_space"):
        return "model"
    if callable(policy):
        return "callable"
    raise PolicyError(f"policy {policy!r} is none of: a callable act(obs) -> action, an SB3/SBX model, a "
                      "model .zip, a run folder, a registered controller name, a ResidualAgent, a "
                      "package.module:function")


def _env_episode(act: Callable[[np.ndarray], np.ndarray], sc: Scenario, seed: int,
                 observation: str) -> dict[str, Any]:
    """One episode of ``act`` on HydroServo-v0 on ``sc``: the suite result."""
    env = gym.make("HydroServo-v0", scenario=sc, observation=observation)
    try:
        obs, _ = env.reset(seed=seed)
        ts, es, us = [], [], []
        status = STATUS_OK
        while True:
            obs, _, terminated, truncated, info = env.step(act(obs))
            ts.append(info["t"])
            es.append(info["error"])
            us.append(info["u"])
            if terminated or truncated:
                if terminated:
                    status = 2 if info.get("termination") == "constraint" else 1
                break
    finally:
        env.close()
    m = episode_metrics(np.array(ts), np.array(es), np.array(us), sc, status == 2)
    return suite_result(m, status, sc)


def _default_name(policy: Any, kind: str) -> str:
    if kind in ("scripted", "run", "zip", "import"):
        return os.fspath(policy)
    if kind == "residual":
        return f"residual:{policy.agent}"
    return getattr(policy, "__name__", type(policy).__name__)


def evaluate(policy: Any, suite: str = "envelope-v0", *, name: str | None = None, limit: int | None = None,
             observation: str = "full", time_actions: bool = True,
             progress: Callable[[int, int], None] | None = None,
             supervisor: bool | SupervisorConfig = False, guard: bool | GuardConfig = False,
             monitor: bool | MonitorConfig = False, scale: float = 1.0) -> dict[str, Any]:
    """Score ``policy`` on every condition of ``suite`` (its first ``limit``), one episode each with the
    condition's seed, judged as the suite summaries are (:func:`suite_result`, :func:`aggregate`).

    ``policy`` is any of: a callable ``act(obs) -> action`` on HydroServo-v0's observation (layout
    ``observation``: "full" or "deployable"), an SB3/SBX model or the path of its ``.zip`` (acting on
    the same observation), a run folder (its selected model on its own residual env,
    :class:`RunEvaluator`), a registered scripted controller name (the compiled rollout), a
    :class:`ResidualAgent` (an agent with its base), or a ``"package.module:function"`` string
    naming a callable. Returns the suite summary's schema with one row ``name`` (default: the
    policy's): ``{"suite", "conditions": [{"id", "scenario", "results": {name: ...}}], "aggregate":
    {name: ...}}`` plus ``"action_cost"`` (median and p99 µs of its calls, when ``time_actions`` and
    the policy runs from Python; a scripted controller's compiled loop is not timed here).

    ``supervisor`` (True, or a :class:`agents.supervisor.SupervisorConfig`): a run folder's agent acts
    under the safety supervisor; each result and the aggregate then add the supervisor's figures
    (:data:`agents.supervisor.STAT_KEYS`: ``intervention_rate``, ``mean_correction``, ...).
    ``guard`` (True, or a :class:`agents.reference_guard.GuardConfig`): a run folder's agent acts
    under the reference-envelope guard of its training family; each result adds ``guard_weight_mean``
    and ``guard_rate``. With both, the supervisor judges the guarded action. ``monitor`` (True, or an
    :class:`agents.performance_monitor.MonitorConfig`): a run folder's agent acts under the
    performance monitor, outside the guard and the supervisor; each result adds
    ``monitor_off_fraction``, ``monitor_probes`` and ``monitor_latched``. ``scale`` K in (0, 1]: a run
    folder's agent acts at K times its action (agents.residual_scale).

    A wrong-shaped or non-finite action, a model for another observation layout, an unknown suite or
    a policy of none of these kinds raise :class:`PolicyError` with a one-line message.
    ``progress(done, total)`` is called after each condition."""
    from hydro_env.observation import OBSERVATION_LAYOUTS
    from hydro_env.suites import SUITES, load, load_data

    if suite not in SUITES:
        raise PolicyError(f"suite = {suite!r} is not one of {list(SUITES)}")
    if observation not in OBSERVATION_LAYOUTS:
        raise PolicyError(f"observation = {observation!r} is not one of {list(OBSERVATION_LAYOUTS)}")
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 1):
        raise PolicyError(f"limit = {limit!r} must be an integer in [1, inf) or None")
    kind = policy_kind(policy)
    if supervisor is not False and kind != "run":
        raise PolicyError(f"supervisor: supervises a run folder's agent, not a {kind} policy")
    if guard is not False and kind != "run":
        raise PolicyError(f"guard: guards a run folder's agent, not a {kind} policy")
    if monitor is not False and kind != "run":
        raise PolicyError(f"monitor: monitors a run folder's agent, not a {kind} policy")
    if scale != 1.0 and kind != "run":
        raise PolicyError(f"scale: scales a run folder's agent, not a {kind} policy")
    label = _default_name(policy, kind) if name is None else name
    scenarios, conditions = load(suite)[:limit], load_data(suite)["conditions"][:limit]
    timers: list[_Timed] = []

    def timed(act: Callable[[np.ndarray], Any]) -> Callable[[np.ndarray], Any]:
        if not time_actions:
            return act
        timers.append(_Timed(act))
        return timers[-1]

    results = []
    if kind == "scripted":
        for i, (sc, c) in enumerate(zip(scenarios, conditions)):
            results.append(scripted_result(os.fspath(policy), sc, int(c["seed"])))
            if progress is not None:
                progress(i + 1, len(scenarios))
    elif kind == "run":
        run = RunEvaluator(os.fspath(policy), supervisor=supervisor, guard=guard, monitor=monitor,
                           scale=scale)
        run.act = timed(run.act)
        for i, (sc, c) in enumerate(zip(scenarios, conditions)):
            (m,) = run.evaluate(sc, [int(c["seed"])])
            results.append({**condition_result(m, sc),
                            **{k: m[k] for k in (*STAT_KEYS, *GUARD_STAT_KEYS, *MONITOR_STAT_KEYS)
                               if k in m}})
            if progress is not None:
                progress(i + 1, len(scenarios))
    elif kind == "residual":
        from agents.sac import agent_config
        from agents.training import residual_env

        cfg = agent_config(policy.agent) if policy.config is None else policy.config
        fixed = None if policy.policy is None else (
            _model_act(policy.policy) if hasattr(policy.policy, "predict") else policy.policy)
        for i, (sc, c) in enumerate(zip(scenarios, conditions)):
            env = residual_env(policy.agent, sc, cfg)
            try:
                act = fixed if fixed is not None else policy.make_policy(env)
                act = _checking(timed(act), env.action_space.shape, label, sc.name)
                (m,) = evaluate_policy(env, act, [int(c["seed"])])
            finally:
                env.close()
            results.append(condition_result(m, sc))
            if progress is not None:
                progress(i + 1, len(scenarios))
    else:
        probe = gym.make("HydroServo-v0", scenario=scenarios[0], observation=observation)
        space, a_shape = probe.observation_space, probe.action_space.shape
        probe.close()
        if kind == "import":
            act = import_callable(os.fspath(policy))
        elif kind in ("zip", "model"):
            model = load_model_zip(policy) if kind == "zip" else policy
            _check_model_space(model, space, label, observation)
            act = _model_act(model)
        else:
            act = policy
        base = timed(act)
        for i, (sc, c) in enumerate(zip(scenarios, conditions)):
            results.append(_env_episode(_checking(base, a_shape, label, sc.name), sc, int(c["seed"]),
                                        observation))
            if progress is not None:
                progress(i + 1, len(scenarios))
    ns = [t for tm in timers for t in tm.ns]
    return {"suite": suite,
            "conditions": [{"id": c["id"], "scenario": scenario_record(sc, c), "results": {label: r}}
                           for sc, c, r in zip(scenarios, conditions, results)],
            "aggregate": {label: {**aggregate(results), **_supervisor_means(results)}},
            "action_cost": action_cost_us(ns) if ns else None}
