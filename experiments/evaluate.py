"""Evaluate scripted controllers and trained agents on a frozen suite of the operating envelope.

    python -m experiments.evaluate --suite envelope-v0 --controller C1 --controller PID \
        [--agent RUN_DIR ...] --out DIR [--backend process|ray] [--address auto|HOST:PORT]

writes ``DIR/summary.json``, ``DIR/summary.md``, ``DIR/az_cdf.png`` and ``DIR/envelope_maps.png``
(C1 and PID, when evaluated). One episode per condition, seeded with the condition's seed (its
measurement noise); scripted controllers run through the compiled batch rollouts
(:func:`agents.rollout.rollout`, bit-identical to the controller run as a policy), two at a time on
threads (the kernels release the GIL); agents through their residual environment on the condition,
one job per run directory, dispatched through ``experiments.backend`` (``--backend process``, the
default, or ``ray``; the figures do not depend on it).

Per condition and controller, over the scenario's steady window (2-10 s): Mz, Az, Sz, RMSE, mean |u|
and the fraction of periods at the saturation (:func:`agents.evaluation.episode_metrics`), and

- ``violated``: the bounds were left (the episode ended on its constraint);
- ``failed``: violated, or a numerical failure, or the tracking was lost: Az above
  ``FAIL_REFERENCE_FRACTION`` (a quarter) of the reference's peak |yd| over the window and above
  ``FAIL_ERROR_SCALES`` (10) error scales (1 mm in Example 3). A wound-up C1 (Az 1e-2 m against a 1 cm
  sine) fails; the PID's nominal 1.3e-3 m on Example 3's 1 cm sine does not.

Aggregates over conditions: median, interquartile mean (mean of the middle 50 %) and mean of Az,
``cvar10_Az`` = the mean Az of the worst 10 % of conditions (at least one), failure and violation
rates. An episode that ends before the window is judged on what there is (and counts as failed).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from agents.controller import CONTROLLERS, make_controller
from agents.evaluation import episode_metrics
from agents.rollout import L_E, L_T, L_U, rollout
from hydro_env.atomic import atomic_write
from hydro_env.core import STATUS_OK
from hydro_env.metrics import MEAN_ABS_U, SATURATION_FRACTION, TRACKING_KEYS, VIOLATED
from hydro_env.reference import reference_grid, reference_kind, reference_to_dict
from hydro_env.scenario import Scenario
from hydro_env.suites import SUITES, load, load_data
from hydro_env.validation import check_choice

FAIL_REFERENCE_FRACTION = 0.25
FAIL_ERROR_SCALES = 10.0
RESULT_KEYS = (*TRACKING_KEYS, VIOLATED, "failed", MEAN_ABS_U, SATURATION_FRACTION)
AGGREGATE_KEYS = ("median_Az", "iqm_Az", "mean_Az", "cvar10_Az", "failure_rate", "violation_rate")
SCRIPTED = tuple(c for c in CONTROLLERS if c != "zero")
# the speed figure's set (issue 10): the paper's controllers and the PID
SPEED_CONTROLLERS = ("C1", "C3", "C4", "C5", "C2", "PID")
MAP_CONTROLLERS = ("C1", "PID")
START_BINS = (0.02, 0.05, 0.1, 0.2, math.inf)  # abs(y0) [m] groups of summary.md
OMEGA_BINS = (math.pi, 1.5 * math.pi, 2.0 * math.pi, math.inf)  # reference omega [rad/s] groups


# ----------------------------------------------------------------------------- per condition
def reference_peak(sc: Scenario) -> float:
    """max |yd| [m] over the steady window, at the control-period samples."""
    t0, t1 = sc.steady_window
    ts = np.arange(round(t0 / sc.control_period), round(t1 / sc.control_period) + 1) * sc.control_period
    out = np.empty((ts.size, 3))
    reference_grid(sc.reference.to_array(), ts, out)
    return float(np.max(np.abs(out[:, 0])))


def is_failed(metrics: dict[str, Any], status: int, sc: Scenario) -> bool:
    """The definition of ``failed`` in the module docstring."""
    az = metrics["Az"]
    lost = az > max(FAIL_REFERENCE_FRACTION * reference_peak(sc), FAIL_ERROR_SCALES * sc.error_scale)
    return bool(status != STATUS_OK or not math.isfinite(az) or lost)


def _result(metrics: dict[str, Any], status: int, sc: Scenario) -> dict[str, Any]:
    m = dict(metrics, violated=bool(metrics["violated"]), failed=is_failed(metrics, status, sc))
    return {k: m[k] for k in RESULT_KEYS}


def scripted_result(name: str, sc: Scenario, seed: int) -> dict[str, Any]:
    """One episode of scripted controller ``name`` on ``sc`` by the compiled rollout."""
    tr = rollout(make_controller(name, sc), sc, seed=seed)
    n = tr.n_steps
    # the policy's view: after step k+1, info["t"] = (k+1) dt, info["error"], and the u applied in it
    t, e, u = tr.log[1:n + 1, L_T], tr.log[1:n + 1, L_E], tr.log[:n, L_U]
    return _result(episode_metrics(t, e, u, sc, tr.violated), tr.status, sc)


def condition_result(metrics: dict[str, Any], sc: Scenario) -> dict[str, Any]:
    """An agent's episode (:meth:`agents.evaluation.RunEvaluator.evaluate`) as a suite result."""
    status = STATUS_OK
    if metrics["violated"]:
        status = 2
    elif metrics["ended_early"]:
        status = 1  # ended early without a violation: a numerical failure
    return _result(metrics, status, sc)


def agent_results(run_dir: str, scenarios: list[Scenario], seeds: list[int]) -> list[dict[str, Any]]:
    """A trained run (:class:`agents.evaluation.RunEvaluator`) on every scenario, one episode each."""
    from agents.evaluation import RunEvaluator

    run = RunEvaluator(run_dir)
    return [condition_result(run.evaluate(sc, [seed])[0], sc) for sc, seed in zip(scenarios, seeds)]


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


# ----------------------------------------------------------------------------- aggregates
def aggregate(results: list[dict[str, Any]]) -> dict[str, float]:
    az = np.sort(np.array([r["Az"] for r in results], dtype=float))
    n = az.size
    q1, q3 = int(math.floor(0.25 * n)), int(math.ceil(0.75 * n))
    worst = max(1, int(math.ceil(0.1 * n)))
    return {"median_Az": float(np.median(az)), "iqm_Az": float(np.mean(az[q1:q3])),
            "mean_Az": float(np.mean(az)), "cvar10_Az": float(np.mean(az[n - worst:])),
            "failure_rate": float(np.mean([r["failed"] for r in results])),
            "violation_rate": float(np.mean([r["violated"] for r in results]))}


def agent_job(job: dict[str, Any]) -> dict[str, Any]:
    """One run directory on the first ``job["limit"]`` conditions of ``job["suite"]`` (a backend job)."""
    conditions = load_data(job["suite"])["conditions"][:job["limit"]]
    scenarios = load(job["suite"])[:job["limit"]]
    return {"results": agent_results(job["run_dir"], scenarios, [int(c["seed"]) for c in conditions])}


def evaluate_suite(suite: str, controllers: list[str], agents: list[str] = (), workers: int = 2,
                   limit: int | None = None, backend: Any = None) -> dict[str, Any]:
    """The summary of ``controllers`` (scripted) and ``agents`` (run directories) on ``suite``
    (its first ``limit`` conditions when given: a smoke run). ``backend``: an
    ``experiments.backend.Backend`` for the agents' jobs; None evaluates them in this process."""
    check_choice("suite", suite, SUITES)
    for c in controllers:
        check_choice("controller", c, SCRIPTED)
    conditions = load_data(suite)["conditions"][:limit]
    scenarios = load(suite)[:limit]
    seeds = [int(c["seed"]) for c in conditions]
    jobs = [(c, i) for c in controllers for i in range(len(scenarios))]
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        done = list(pool.map(lambda job: scripted_result(job[0], scenarios[job[1]], seeds[job[1]]), jobs))
    per: dict[str, list[dict[str, Any]]] = {c: [] for c in controllers}
    for (c, _), r in zip(jobs, done):
        per[c].append(r)
    if agents and backend is not None:
        from experiments.backend import run_jobs

        jobs_a = [{"run_dir": str(r), "suite": suite, "limit": limit} for r in agents]
        for job, res in zip(jobs_a, run_jobs(agent_job, jobs_a, backend)):
            per[job["run_dir"]] = res["results"]
    else:
        for run_dir in agents:
            per[str(run_dir)] = agent_results(str(run_dir), scenarios, seeds)
    names = list(per)
    return {
        "suite": suite,
        "conditions": [{"id": cond["id"], "scenario": scenario_record(sc, cond),
                        "results": {name: per[name][i] for name in names}}
                       for i, (cond, sc) in enumerate(zip(conditions, scenarios))],
        "aggregate": {name: aggregate(per[name]) for name in names},
    }


def time_suite_scripted(suite: str = "envelope-v0", controllers: tuple[str, ...] = SPEED_CONTROLLERS,
                        workers: int = 2, limit: int | None = None) -> dict[str, Any]:
    """Wall and process CPU time [s] of :func:`evaluate_suite` for scripted controllers, the kernels
    compiled (or loaded from the cache) first. The CPU time counts both threads: on a loaded machine
    it is the steadier figure, and wall ~ CPU / workers when the cores are free."""
    sc = load(suite)[0]
    for c in controllers:  # compile (or load) the kernels outside the timing
        rollout(make_controller(c, sc), sc.with_overrides(duration=0.01), seed=0)
    t0, c0 = time.perf_counter(), time.process_time()
    summary = evaluate_suite(suite, list(controllers), workers=workers, limit=limit)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"suite_scripted_s": wall, "suite_scripted_cpu_s": cpu, "suite": suite,
            "controllers": list(controllers), "conditions": len(summary["conditions"]),
            "workers": workers, "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None}


# ----------------------------------------------------------------------------- outputs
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


def _save(fig: Any, path: Path) -> str:
    import matplotlib.pyplot as plt

    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=90, format="png"))
    plt.close(fig)
    return path.name


def plot_cdf(summary: dict[str, Any], path: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.8))
    for name in summary["aggregate"]:
        az = np.sort([c["results"][name]["Az"] for c in summary["conditions"]])
        ax.step(az, np.arange(1, az.size + 1) / az.size, where="post", label=name)
    ax.set_xscale("log")
    ax.set_xlabel("Az over the steady window (m)")
    ax.set_ylabel("fraction of conditions")
    ax.set_title(f"{summary['suite']}: CDF of per-condition Az")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def plot_maps(summary: dict[str, Any], path: Path) -> str | None:
    """Az of C1 and PID (log colour) over start x reference frequency and mismatch x friction."""
    names = [n for n in MAP_CONTROLLERS if n in summary["aggregate"]]
    if not names:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    conds = summary["conditions"]
    az_all = [c["results"][n]["Az"] for c in conds for n in names]
    pos = [a for a in az_all if a > 0 and math.isfinite(a)]
    norm = LogNorm(vmin=min(pos), vmax=max(pos))
    axes_def = (("y0", "start y0 (m)", "reference_omega", "reference frequency (rad/s)", False),
                ("true_flow_gain_ratio", "true / nominal flow gain ku", "true_coulomb_force",
                 "Coulomb friction (N)", True))
    fig, axes = plt.subplots(len(names), 2, figsize=(10, 3.8 * len(names)), squeeze=False,
                             constrained_layout=True)
    sc = None
    for i, n in enumerate(names):
        for j, (xk, xl, yk, yl, plant_map) in enumerate(axes_def):
            ax = axes[i, j]
            # the plant map shows the conditions whose plant is drawn (the mismatch families)
            sel = [c for c in conds if not plant_map or c["scenario"]["base"] != "example3"]
            x = np.array([c["scenario"][xk] for c in sel])
            y = np.array([c["scenario"][yk] for c in sel])
            az = np.array([c["results"][n]["Az"] for c in sel])
            fail = np.array([c["results"][n]["failed"] for c in sel], dtype=bool)
            sc = ax.scatter(x[~fail], y[~fail], c=az[~fail], norm=norm, cmap="viridis", s=40,
                            edgecolors="k", linewidths=0.3, label="tracked")
            ax.scatter(x[fail], y[fail], c=az[fail], norm=norm, cmap="viridis", s=70, marker="X",
                       edgecolors="r", linewidths=0.8, label="failed")
            ax.set_xlabel(xl)
            ax.set_ylabel(yl)
            what = "mismatch conditions" if plant_map else "all conditions"
            ax.set_title(f"{n} on {summary['suite']} ({what})", fontsize=10)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="best")
    fig.colorbar(sc, ax=axes.ravel().tolist(), label="Az (m), log scale")
    return _save(fig, path)


def write_outputs(summary: dict[str, Any], out: Path, meta: dict[str, Any], figures: bool = True
                  ) -> list[str]:
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "summary.json", lambda tmp: Path(tmp).write_text(json.dumps(summary, indent=1) + "\n"))
    atomic_write(out / "summary.md", lambda tmp: Path(tmp).write_text(summary_markdown(summary, meta)))
    atomic_write(out / "run.json", lambda tmp: Path(tmp).write_text(json.dumps(meta, indent=1) + "\n"))
    written = ["summary.json", "summary.md", "run.json"]
    if figures:
        written.append(plot_cdf(summary, out / "az_cdf.png"))
        m = plot_maps(summary, out / "envelope_maps.png")
        if m:
            written.append(m)
    return written


def main(argv: list[str] | None = None) -> int:
    from experiments.backend import add_backend_arguments, backend_from_args
    from experiments.cli import out_dir_arg

    p = argparse.ArgumentParser(prog="python -m experiments.evaluate", description=__doc__.split("\n")[0])
    p.add_argument("--suite", required=True, choices=SUITES)
    p.add_argument("--controller", action="append", default=[], choices=SCRIPTED,
                   help="a scripted controller (repeatable)")
    p.add_argument("--agent", action="append", default=[], metavar="RUN_DIR",
                   help="a trained run's directory (repeatable)")
    p.add_argument("--out", required=True, type=out_dir_arg)
    p.add_argument("--workers", type=int, default=2,
                   help="threads for the scripted rollouts, and workers for the agents' jobs")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--limit", type=int, default=None, metavar="N",
                   help="only the suite's first N conditions (a smoke run)")
    add_backend_arguments(p, workers=None)
    args = p.parse_args(argv)
    try:
        backend = backend_from_args(args)
    except ValueError as e:
        p.error(str(e))
    if args.limit is not None and args.limit < 1:
        p.error(f"--limit {args.limit} is outside the allowed range [1, inf)")
    if not args.controller and not args.agent:
        p.error("give at least one --controller or --agent")
    for run_dir in args.agent:
        if not (Path(run_dir) / "config.json").is_file():
            p.error(f"--agent {run_dir!r}: no config.json there (not a run directory)")
    t0, c0 = time.perf_counter(), time.process_time()
    summary = evaluate_suite(args.suite, args.controller, args.agent, args.workers, args.limit,
                             backend=backend if args.agent else None)
    load_avg = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    meta = {"command": "python -m experiments.evaluate " + " ".join(sys.argv[1:] if argv is None else argv),
            "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
            "load_average": load_avg, "machine": f"{platform.machine()}, {os.cpu_count()} CPUs",
            "python": platform.python_version(), "suite": args.suite,
            "seeds": "each condition's own (suite file)", "backend": backend.name}
    written = write_outputs(summary, args.out, meta, figures=not args.no_figures)
    for n, a in summary["aggregate"].items():
        print(f"{n:>12}: median Az {a['median_Az']:.3g} m, cvar10 {a['cvar10_Az']:.3g} m, "
              f"failure rate {a['failure_rate']:.3f}, violation rate {a['violation_rate']:.3f}")
    print(f"wrote {', '.join(written)} to {args.out} in {meta['wall_s']:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
