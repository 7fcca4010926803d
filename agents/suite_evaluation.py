"""Scripted controllers and trained runs on a frozen suite of the operating envelope: the library
part of ``python -m experiments.evaluate`` (which only adds the command line, files and figures).

One episode per condition, seeded with the condition's seed (its measurement noise); scripted
controllers run through the compiled batch rollouts (:func:`agents.rollout.rollout`, bit-identical to
the controller run as a policy), several at a time on threads (the kernels release the GIL); agents
through their residual environment on the condition, one job per run directory, through a job
mapper (``run_jobs(fn, jobs) -> results``, e.g. ``agents.job_backend.run_jobs`` bound to a backend)
or in this process.

Per condition and controller, over the scenario's steady window (2-10 s): Mz, Az, Sz, RMSE, mean |u|
and the fraction of periods at the saturation (:func:`agents.evaluation.episode_metrics`), and

- ``violated``: the bounds were left (the episode ended on its constraint);
- ``failed``: violated, or a numerical failure, or the tracking was lost: Az above
  ``FAIL_REFERENCE_FRACTION`` (a quarter) of the reference's peak |yd| over the window and above
  ``FAIL_ERROR_SCALES`` (10) error scales (1 mm in Example 3). A wound-up C1 (Az 1e-2 m against a 1 cm
  sine) fails; the PID's nominal 1.3e-3 m on Example 3's 1 cm sine does not.

Aggregates over conditions (:func:`agents.evaluation.aggregate`): median, interquartile mean (mean
of the middle 50 %) and mean of Az, ``cvar10_Az`` = the mean Az of the worst 10 % of conditions (at
least one), failure and violation rates. An episode that ends before the window is judged on what
there is (and counts as failed).

The per-condition schema (``RESULT_KEYS``, :func:`is_failed`, :func:`scripted_result`, ...) is defined
in :mod:`agents.evaluation`, beside the public ``evaluate``, and re-exported here.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import gymnasium as gym
import numpy as np

from agents.controller import CONTROLLERS, make_controller
from agents.evaluation import (
    AGGREGATE_KEYS,
    FAIL_ERROR_SCALES,
    FAIL_REFERENCE_FRACTION,
    RESULT_KEYS,
    RunEvaluator,
    action_cost_us,
    aggregate,
    condition_result,
    is_failed,
    reference_peak,
    scenario_record,
    scripted_result,
    suite_result,
)
from agents.policy import ScriptedPolicy
from agents.rollout import rollout
from hydro_env.scenario import Scenario
from hydro_env.suites import SUITES, load, load_data
from hydro_env.validation import check_choice

# the fixed trajectories' evaluation seeds: 10000, 10001, ... (apart from training seeds and
# from the suites, whose seed is the condition's)
EVAL_SEED0 = 10_000

__all__ = ["AGGREGATE_KEYS", "EVAL_SEED0", "aggregate_one",
           "FAIL_ERROR_SCALES", "FAIL_REFERENCE_FRACTION", "RESULT_KEYS", "SCRIPTED",
           "SPEED_CONTROLLERS", "JobMapper", "agent_job", "agent_results", "aggregate", "condition_result",
           "evaluate_suite", "is_failed", "reference_peak", "scenario_record", "scripted_action_cost",
           "scripted_result", "suite_result", "summary_markdown", "time_suite_scripted", "suite_conditions"]

SCRIPTED = tuple(c for c in CONTROLLERS if c != "zero")
# the speed figure's set (issue 10): the paper's controllers and the PID
SPEED_CONTROLLERS = ("C1", "C3", "C4", "C5", "C2", "PID")
START_BINS = (0.02, 0.05, 0.1, 0.2, math.inf)  # abs(y0) [m] groups of summary.md
OMEGA_BINS = (math.pi, 1.5 * math.pi, 2.0 * math.pi, math.inf)  # reference omega [rad/s] groups

# fn(job) -> result over a list of jobs, results in the jobs' order (a backend's run_jobs)
JobMapper = Callable[[Callable[[dict[str, Any]], dict[str, Any]], Sequence[dict[str, Any]]],
                     list[dict[str, Any]]]


def suite_conditions(suite: str, limit: int | None = None) -> tuple[list[Scenario], list[dict[str, Any]]]:
    """The suite's first ``limit`` (all when None) scenarios and condition records."""
    check_choice("suite", suite, SUITES)
    return load(suite)[:limit], load_data(suite)["conditions"][:limit]


def agent_results(run_dir: str, scenarios: list[Scenario], seeds: list[int]) -> list[dict[str, Any]]:
    """A trained run (:class:`agents.evaluation.RunEvaluator`) on every scenario, one episode each."""
    run = RunEvaluator(run_dir)
    return [condition_result(run.evaluate(sc, [seed])[0], sc) for sc, seed in zip(scenarios, seeds)]


def agent_job(job: dict[str, Any]) -> dict[str, Any]:
    """One run directory on the first ``job["limit"]`` conditions of ``job["suite"]`` (a backend job)."""
    scenarios, conditions = suite_conditions(job["suite"], job["limit"])
    return {"results": agent_results(job["run_dir"], scenarios, [int(c["seed"]) for c in conditions])}


def scripted_results(controllers: Sequence[str], scenarios: list[Scenario], seeds: list[int],
                     workers: int = 2) -> dict[str, list[dict[str, Any]]]:
    """Every scripted controller on every scenario (seed i on scenario i), ``workers`` threads."""
    for c in controllers:
        check_choice("controller", c, SCRIPTED)
    jobs = [(c, i) for c in controllers for i in range(len(scenarios))]
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        done = list(pool.map(lambda job: scripted_result(job[0], scenarios[job[1]], seeds[job[1]]), jobs))
    per: dict[str, list[dict[str, Any]]] = {c: [] for c in controllers}
    for (c, _), r in zip(jobs, done):
        per[c].append(r)
    return per


def summary_of(suite: str, scenarios: list[Scenario], conditions: list[dict[str, Any]],
               per: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """The suite summary's schema: per condition its id, scenario record and each row's result; the
    aggregate per row."""
    names = list(per)
    return {
        "suite": suite,
        "conditions": [{"id": cond["id"], "scenario": scenario_record(sc, cond),
                        "results": {name: per[name][i] for name in names}}
                       for i, (cond, sc) in enumerate(zip(conditions, scenarios))],
        "aggregate": {name: aggregate(per[name]) for name in names},
    }


def evaluate_suite(suite: str, controllers: Sequence[str], agents: Sequence[str] = (), workers: int = 2,
                   limit: int | None = None, run_jobs: JobMapper | None = None,
                   scenarios: list[Scenario] | None = None,
                   conditions: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """The summary of ``controllers`` (scripted) and ``agents`` (run directories) on ``suite``
    (its first ``limit`` conditions when given: a smoke run). ``run_jobs`` maps the agents' jobs
    (:func:`agent_job`) onto workers; None evaluates them in this process. ``scenarios`` and
    ``conditions`` replace the suite's own (already cut to ``limit``) for the scripted rows."""
    check_choice("suite", suite, SUITES)
    if scenarios is None or conditions is None:
        scenarios, conditions = suite_conditions(suite, limit)
    seeds = [int(c["seed"]) for c in conditions]
    per = scripted_results(controllers, scenarios, seeds, workers)
    if agents and run_jobs is not None:
        jobs_a = [{"run_dir": str(r), "suite": suite, "limit": limit} for r in agents]
        for job, res in zip(jobs_a, run_jobs(agent_job, jobs_a)):
            per[job["run_dir"]] = res["results"]
    else:
        for run_dir in agents:
            per[str(run_dir)] = agent_results(str(run_dir), scenarios, seeds)
    return summary_of(suite, scenarios, conditions, per)


def load_average() -> list[float] | None:
    return list(os.getloadavg()) if hasattr(os, "getloadavg") else None


def warm_scripted(controllers: Sequence[str], sc: Scenario) -> None:
    """Compile (or load from the cache) the rollout kernels, so that timings leave them out."""
    for c in controllers:
        rollout(make_controller(c, sc), sc.with_overrides(duration=0.01), seed=0)


def time_suite_scripted(suite: str = "envelope-v0", controllers: tuple[str, ...] = SPEED_CONTROLLERS,
                        workers: int = 2, limit: int | None = None) -> dict[str, Any]:
    """Wall and process CPU time [s] of :func:`evaluate_suite` for scripted controllers, the kernels
    compiled (or loaded from the cache) first. The CPU time counts both threads: on a loaded machine
    it is the steadier figure, and wall ~ CPU / workers when the cores are free."""
    warm_scripted(controllers, load(suite)[0])
    t0, c0 = time.perf_counter(), time.process_time()
    summary = evaluate_suite(suite, list(controllers), workers=workers, limit=limit)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"suite_scripted_s": wall, "suite_scripted_cpu_s": cpu, "suite": suite,
            "controllers": list(controllers), "conditions": len(summary["conditions"]),
            "workers": workers, "load_average": load_average()}


def scripted_action_cost(name: str, sc: Scenario, seed: int, steps: int = 2000) -> dict[str, float | int]:
    """The wall time of one command of scripted controller ``name``, called from Python on the
    measurements of its own closed loop on HydroServo-v0 (``steps`` periods of ``sc``): median and
    p99 [µs] (:func:`agents.evaluation.action_cost_us`). It counts the call's dispatch, as a policy
    pays it; inside the compiled batch rollout the law costs less."""
    env = gym.make("HydroServo-v0", scenario=sc)
    try:
        policy = ScriptedPolicy(name, env)
        base = env.unwrapped
        env.reset(seed=seed)
        policy.reset()
        ns = []
        for _ in range(steps):
            t0 = time.perf_counter_ns()
            u = policy.controller(base.sim.meas)
            ns.append(time.perf_counter_ns() - t0)
            _, _, terminated, truncated, _ = env.step(np.array([u / base.core.u_max], dtype=np.float32))
            if terminated or truncated:
                break
    finally:
        env.close()
    return action_cost_us(ns)


# ----------------------------------------------------------------------------- summary.md
def _fmt(x: float) -> str:
    return f"{x:.3g}" if isinstance(x, float) else str(x)


def summary_markdown(summary: dict[str, Any], meta: dict[str, Any]) -> str:
    names = list(summary["aggregate"])
    lines = [f"# {summary['suite']}: {len(summary['conditions'])} conditions", "",
             f"Command: `{meta['command']}`  ",
             f"Machine: {meta['machine']}; wall time {meta['wall_s']:.1f} s, process CPU time "
             f"{meta['cpu_s']:.1f} s, load average {meta['load_average']}", "",
             "| controller | " + " | ".join(AGGREGATE_KEYS) + " |",
             "|---" * (len(AGGREGATE_KEYS) + 1) + "|"]
    for n in names:
        a = summary["aggregate"][n]
        lines.append(f"| {n} | " + " | ".join(_fmt(a[k]) for k in AGGREGATE_KEYS) + " |")
    lines += ["", "Failure rate and median Az by family, reference kind, start and reference frequency:", "",
              "| group | conditions | " + " | ".join(f"{n} failed / median Az" for n in names) + " |",
              "|---" * (2 + len(names)) + "|"]
    def start_bin(c: dict[str, Any]) -> str:
        y = abs(c["scenario"]["y0"])
        edges = (0.0, *START_BINS)
        i = next(i for i, b in enumerate(START_BINS) if y < b)
        return f"{edges[i]:g} <= abs(y0) < {START_BINS[i]:g} m"

    def omega_bin(c: dict[str, Any]) -> str:
        w = c["scenario"]["reference_omega"]
        edges = (0.0, *OMEGA_BINS)
        i = next(i for i, b in enumerate(OMEGA_BINS) if w < b)
        return f"{edges[i] / math.pi:g} pi <= omega_ref < {OMEGA_BINS[i] / math.pi:g} pi rad/s"

    groupings = [lambda c: c["scenario"]["family"], lambda c: c["scenario"]["reference_kind"], start_bin,
                 omega_bin]
    for key in groupings:
        for group in sorted({key(c) for c in summary["conditions"]}):
            sel = [c for c in summary["conditions"] if key(c) == group]
            cells = [f"{np.mean([c['results'][n]['failed'] for c in sel]):.2f} / "
                     f"{np.median([c['results'][n]['Az'] for c in sel]):.2e}" for n in names]
            lines.append(f"| {group} | {len(sel)} | " + " | ".join(cells) + " |")
    lines += ["", "Az of the conditions that did not fail (min / median / max), by family:", "",
              "| family | " + " | ".join(names) + " |", "|---" * (1 + len(names)) + "|"]
    for fam in sorted({c["scenario"]["family"] for c in summary["conditions"]}):
        cells = []
        for n in names:
            az = [c["results"][n]["Az"] for c in summary["conditions"]
                  if c["scenario"]["family"] == fam and not c["results"][n]["failed"]]
            cells.append(f"{len(az)}: {min(az):.2e} / {np.median(az):.2e} / {max(az):.2e}" if az else "none")
        lines.append(f"| {fam} | " + " | ".join(cells) + " |")
    lines += ["", "Az [m] over the steady window; `failed`: the bounds were left, a numerical failure, or "
              f"Az > max({FAIL_REFERENCE_FRACTION} x peak |yd| over the window, {FAIL_ERROR_SCALES:g} error "
              "scales); `cvar10_Az`: mean Az of the worst 10 % of conditions; `iqm_Az`: mean of the middle "
              "50 %. One episode per condition, seeded with the condition's seed.", "",
              "| condition | reference | y0 (m) | omega_ref (rad/s) | "
              + " | ".join(f"Az {n}" for n in names) + " |",
              "|---" * (4 + len(names)) + "|"]
    for c in summary["conditions"]:
        s = c["scenario"]
        cells = []
        for n in names:
            r = c["results"][n]
            flag = " (V)" if r["violated"] else (" (F)" if r["failed"] else "")
            cells.append(f"{r['Az']:.2e}{flag}")
        lines.append(f"| {c['id']} | {s['reference_kind']} | {s['y0']:+.3f} | {s['reference_omega']:.2f} | "
                     + " | ".join(cells) + " |")
    lines += ["", "(V): the bounds were left; (F): failed otherwise."]
    return "\n".join(lines) + "\n"


def _az(results: list[dict[str, Any]]) -> np.ndarray:
    return np.array([r["Az"] for r in results], dtype=float)


def aggregate_one(results: list[dict[str, Any]], base: list[dict[str, Any]] | None) -> dict[str, Any]:
    """:func:`aggregate` plus the win rate against ``base`` (same conditions)."""
    agg: dict[str, Any] = aggregate(results)
    agg["win_rate"] = None if base is None else float(np.mean(_az(results) < _az(base)))
    return agg
