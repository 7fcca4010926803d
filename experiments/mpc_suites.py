"""MPC and MPC-oracle on the frozen suites and the fixed trajectories (issue 31).

    python -m experiments.mpc_suites --out results/mpc [--suite envelope-v0 ...] [--controller MPC ...]
        [--fixed] [--limit N] [--workers 2] [--backend process|ray] [--cache DIR]

One episode per condition, seeded with the condition's seed, through :func:`agents.rollout.rollout`
(the controller object's Python loop over the simulation kernel; C1-AW through the compiled loop),
scored as the suites score every controller (:func:`agents.evaluation.suite_result`). Each episode
also records the MPC's own figures (:meth:`agents.mpc.MPCController.stats`: solve time percentiles,
wall and thread CPU, sweeps, fallbacks). ``--fixed``: the fixed trajectories example3, mismatch and
mismatch_valve with evaluation seeds 10000-10004.

Writes ``OUT/summary.json`` (per condition and controller, the aggregates, the solve-time figures per
suite, the wall time) and ``OUT/summary.md``; per-episode results are kept in ``--cache`` (default
``OUT/episodes``) so that an interrupted run resumes. ``OUT`` belongs to this job (``owner.json``,
agents.output_folder): another job's folder is refused unless ``--overwrite``, and it is locked
while written.

    python -m experiments.mpc_suites --sensitivity --out results/mpc

instead runs the MPC's design battery (:data:`SENSITIVITY_CASES`, 3 s each, seed 1, Az over 1.5-3 s)
for the default settings and the variants of :data:`SENSITIVITY_VARIANTS` (the valve model's
bandwidth, the velocity weight) and writes ``OUT/sensitivity.json`` and ``OUT/sensitivity.md``.

    python -m experiments.mpc_suites --draws --out results/mpc

instead runs MPC-adaptive's design check: the controllers and bank variants of :data:`DRAW_VARIANTS`
on fresh draws (seeds 50000-50031, not the suites') of the training family, the broad one and the
ood one (:data:`DRAW_FAMILIES`), one episode each seeded with its draw's seed, and writes
``OUT/bank_design.json`` and ``OUT/bank_design.md`` (per family and variant: the median Az, the
geometric mean against the MPC, the worst ratio to C1-AW, conditions over 1.1 x C1-AW, failures).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.controller import make_controller
from agents.evaluation import AGGREGATE_KEYS, aggregate, episode_metrics, suite_result
from agents.job_backend import Backend, add_backend_arguments, backend_from_args, run_jobs
from agents.output_folder import OutputFolderError, Owner, check_folder, claim_folder
from agents.rollout import L_E, L_T, L_U, rollout
from hydro_env.atomic import atomic_write_json, atomic_write_text
from hydro_env.families import draw_scenario
from hydro_env.scenarios import make_scenario
from hydro_env.suites import SUITES, load, load_data

CONTROLLERS = ("MPC", "MPC-oracle", "C1-AW")
FIXED = ("example3", "mismatch", "mismatch_valve")
FIXED_SEEDS = tuple(range(10000, 10005))
# the design battery: an ideal valve to the OOD families' slowest (20 Hz), and the worst OOD plant
SENSITIVITY_CASES: tuple[tuple[str, dict[str, float]], ...] = (
    ("example3", {}), ("example3", {"valve_bandwidth_hz": 100.0}), ("example3", {"valve_bandwidth_hz": 40.0}),
    ("example3", {"valve_bandwidth_hz": 20.0}), ("mismatch", {}), ("mismatch_valve", {}),
    ("mismatch", {"valve_bandwidth_hz": 30.0, "mismatch_flow_gain": 0.6, "coulomb_force": 150.0,
                  "stribeck_force": 200.0}))
SENSITIVITY_VARIANTS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("MPC", {}), ("MPC", {"valve_bandwidth_hz": 0.0}), ("MPC", {"valve_bandwidth_hz": 40.0}),
    ("MPC", {"valve_bandwidth_hz": 80.0}), ("MPC", {"q_v": 0.0}), ("MPC", {"q_v": 0.1}),
    ("MPC", {"valve_bandwidth_hz": 0.0, "q_v": 0.0}), ("MPC-adaptive", {}), ("MPC-oracle", {}))


# MPC-adaptive's design check: fresh draws of the training, broad and ood families; the bank of
# record against the rejected variants (an ideal-valve member; a finer bank)
DRAW_FAMILIES = ("envelope-random", "envelope-broad", "envelope-ood")
DRAW_SEEDS = tuple(range(50_000, 50_032))
DRAW_VARIANTS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("C1-AW", {}), ("MPC", {}), ("MPC-adaptive", {}),
    ("MPC-adaptive", {"valve_bank_hz": (0.0, 120.0, 60.0, 40.0, 30.0, 20.0)}),
    ("MPC-adaptive", {"valve_bank_hz": (120.0, 80.0, 60.0, 45.0, 35.0, 27.0, 20.0)}))


def draw_job(job: dict[str, Any]) -> dict[str, Any]:
    """One draw: job = {"controller", "settings", "family", "seed"}."""
    sc = draw_scenario(job["family"], job["seed"])
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in job["settings"].items()}
    tr = rollout(make_controller(job["controller"], sc, **kw), sc, seed=job["seed"])
    return {**_scored(tr, sc), "valve_bandwidth_hz": sc.true_plant.valve_bandwidth_hz, **(tr.stats or {})}


def _scored(tr: Any, sc: Any) -> dict[str, Any]:
    """A rollout's suite result, from the policy's view of its log (agents.evaluation.scripted_result)."""
    n = tr.n_steps
    t, e, u = tr.log[1:n + 1, L_T], tr.log[1:n + 1, L_E], tr.log[:n, L_U]
    return suite_result(episode_metrics(t, e, u, sc, tr.violated), tr.status, sc)


def _variant_name(c: str, kw: dict[str, Any]) -> str:
    return f"{c} {kw}" if kw else c


def bank_design(out: Path, backend: Backend) -> None:
    jobs = [{"controller": c, "settings": kw, "family": f, "seed": s}
            for f in DRAW_FAMILIES for s in DRAW_SEEDS for c, kw in DRAW_VARIANTS]
    t0 = time.perf_counter()
    results = run_jobs(draw_job, jobs, backend)
    wall = time.perf_counter() - t0
    rows = [{**j, **r} for j, r in zip(jobs, results)]
    table = bank_design_table(rows)
    atomic_write_json(out / "bank_design.json", {"wall_s": wall, "seeds": list(DRAW_SEEDS), "table": table,
                                                 "rows": rows})
    text = bank_design_markdown(table, wall)
    atomic_write_text(out / "bank_design.md", text)
    print(text, end="")


def bank_design_table(rows: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, float]]]:
    """Per family and variant of the design check's rows (as run or as read back from its JSON)."""
    def key(c: str, kw: dict[str, Any]) -> str:
        return c + json.dumps(kw, sort_keys=True)

    def pick(fam: str, c: str, kw: dict[str, Any]) -> list[dict[str, Any]]:
        return [r for r in rows if r["family"] == fam and key(r["controller"], r["settings"]) == key(c, kw)]

    table: dict[str, dict[str, dict[str, float]]] = {}
    for f in DRAW_FAMILIES:
        ref = np.array([r["Az"] for r in pick(f, "C1-AW", {})])
        mpc = np.array([r["Az"] for r in pick(f, "MPC", {})])
        table[f] = {}
        for c, kw in DRAW_VARIANTS:
            rs = pick(f, c, kw)
            a = np.array([r["Az"] for r in rs])
            cost = [r["solve_cpu_ms_median"] for r in rs if "solve_cpu_ms_median" in r]
            table[f][_variant_name(c, kw)] = {
                "median_Az": float(np.median(a)), "geo_vs_mpc": float(np.exp(np.mean(np.log(a / mpc)))),
                "worst_vs_mpc": float((a / mpc).max()), "worst_vs_c1_aw": float((a / ref).max()),
                "over_1.1_c1_aw": int((a > 1.1 * ref).sum()), "failed": int(sum(r["failed"] for r in rs)),
                "solve_cpu_ms_median": float(np.median(cost)) if cost else math.nan,
                "solve_cpu_ms_p99_worst": max((r["solve_cpu_ms_p99"] for r in rs if "solve_cpu_ms_p99" in r),
                                              default=math.nan)}
    return table


def _ms(x: float | None) -> str:
    # a compiled law records no solve time (NaN, null once written as JSON)
    return "-" if x is None or math.isnan(x) else f"{x:.3f}"


def bank_design_markdown(table: dict[str, dict[str, dict[str, float]]], wall: float) -> str:
    lines = ["# MPC-adaptive's design check", "",
             f"`python -m experiments.mpc_suites --draws --out results/mpc`: fresh draws {DRAW_SEEDS[0]}-"
             f"{DRAW_SEEDS[-1]} of each family, one 10 s episode each seeded with its draw's seed; "
             f"{wall:.0f} s.",
             "Geometric mean and worst of Az over the MPC's; worst over C1-AW's; draws above 1.1 x C1-AW; "
             "failed episodes; the solve's thread CPU time per period [ms]: the median over draws of each "
             "episode's median, and the worst episode's p99.", "",
             "| family | controller, settings | median Az (m) | geo / MPC | worst / MPC | worst / C1-AW | "
             "> 1.1 x C1-AW | failed | CPU ms median | worst p99 |", "|---" * 10 + "|"]
    for f, t in table.items():
        for name, v in t.items():
            lines.append(f"| {f} | {name} | {v['median_Az']:.3g} | {v['geo_vs_mpc']:.3f} | "
                         f"{v['worst_vs_mpc']:.2f} | {v['worst_vs_c1_aw']:.2f} | {v['over_1.1_c1_aw']} | "
                         f"{v['failed']} | {_ms(v['solve_cpu_ms_median'])} | "
                         f"{_ms(v['solve_cpu_ms_p99_worst'])} |")
    return "\n".join(lines) + "\n"


def episode_job(job: dict[str, Any]) -> dict[str, Any]:
    """One episode: job = {"controller", "seed", and "suite" + "index" or "scenario"}."""
    if "suite" in job:
        sc = load(job["suite"])[job["index"]]
    else:
        sc = make_scenario(job["scenario"])
    t0, c0 = time.perf_counter(), time.process_time()
    tr = rollout(make_controller(job["controller"], sc), sc, seed=job["seed"])
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {**_scored(tr, sc), "status": tr.status, "episode_wall_s": wall, "episode_cpu_s": cpu,
            **(tr.stats or {})}


def sensitivity_job(job: dict[str, Any]) -> dict[str, Any]:
    """One battery case: job = {"controller", "settings", "scenario", "overrides"}."""
    sc = make_scenario(job["scenario"], duration=3.0, **job["overrides"])
    tr = rollout(make_controller(job["controller"], sc, **job["settings"]), sc, seed=1)
    e = tr[L_E][int(round(1.5 / sc.control_period)):]
    return {"Az": float(np.mean(np.abs(e))), "status": tr.status,
            "mean_abs_u": float(np.mean(np.abs(tr[L_U]))), **(tr.stats or {})}


def sensitivity(out: Path, backend: Backend) -> None:
    jobs = [{"controller": c, "settings": kw, "scenario": name, "overrides": ov}
            for c, kw in SENSITIVITY_VARIANTS for name, ov in SENSITIVITY_CASES]
    t0 = time.perf_counter()
    results = run_jobs(sensitivity_job, jobs, backend)
    wall = time.perf_counter() - t0
    rows = [{**j, **r} for j, r in zip(jobs, results)]
    atomic_write_json(out / "sensitivity.json", {"wall_s": wall, "rows": rows})
    heads = [f"{n} {ov}" if ov else n for n, ov in SENSITIVITY_CASES]
    lines = ["# The MPC's design battery", "",
             "`python -m experiments.mpc_suites --sensitivity --out results/mpc`: 3 s episodes, seed 1, "
             f"Az [m] over 1.5-3 s (mean |u| [V] after the slash); {wall:.0f} s.", "",
             "| controller, settings | " + " | ".join(heads) + " |", "|---" * (len(heads) + 1) + "|"]
    for c, kw in SENSITIVITY_VARIANTS:
        cells = [f"{r['Az']:.2e} / {r['mean_abs_u']:.1f}" + (" (V)" if r["status"] == 2 else "")
                 for r in rows if r["controller"] == c and r["settings"] == kw]
        lines.append(f"| {c} {kw or '(defaults)'} | " + " | ".join(cells) + " |")
    atomic_write_text(out / "sensitivity.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


def _jobs(suites: list[str], controllers: list[str], fixed: bool, limit: int | None) -> list[dict[str, Any]]:
    jobs = []
    for s in suites:
        conds = load_data(s)["conditions"][:limit]
        jobs += [{"controller": c, "suite": s, "index": i, "id": cond["id"], "seed": int(cond["seed"])}
                 for c in controllers for i, cond in enumerate(conds)]
    if fixed:
        jobs += [{"controller": c, "scenario": name, "id": f"{name}/seed{seed}", "seed": seed}
                 for c in controllers for name in FIXED for seed in FIXED_SEEDS]
    return jobs


def _job_file(cache: Path, job: dict[str, Any]) -> Path:
    return cache / job["controller"] / (job["id"].replace("/", "__") + ".json")


def cost_summary(results: list[dict[str, Any]]) -> dict[str, float]:
    """Solve-time figures over episodes: the median of the episodes' medians, the largest p95, p99
    and max (wall and thread CPU), the fallback and unconverged fractions of all periods."""
    if not results or "periods" not in results[0]:
        return {}
    periods = sum(r["periods"] for r in results)
    out: dict[str, float] = {"periods": periods}
    for key in ("solve_ms", "solve_cpu_ms"):
        out[f"{key}_median"] = float(np.median([r[f"{key}_median"] for r in results]))
        for q in ("p95", "p99", "max"):
            out[f"{key}_{q}_worst"] = float(max(r[f"{key}_{q}"] for r in results))
        out[f"{key}_p99_median"] = float(np.median([r[f"{key}_p99"] for r in results]))
    out["fallbacks"] = int(sum(r["fallbacks"] for r in results))
    out["fallback_fraction"] = out["fallbacks"] / max(periods, 1)
    out["not_converged_fraction"] = sum(r["not_converged"] for r in results) / max(periods, 1)
    out["sweeps_mean"] = float(np.mean([r["sweeps_mean"] for r in results]))
    out["sweeps_max"] = float(max(r["sweeps_max"] for r in results))
    out["episode_wall_s_sum"] = float(sum(r["episode_wall_s"] for r in results))
    if all("episode_cpu_s" in r for r in results):  # the worker's CPU time (one episode at a time)
        out["episode_cpu_s_sum"] = float(sum(r["episode_cpu_s"] for r in results))
    return out


def summarise(jobs: list[dict[str, Any]], results: list[dict[str, Any]]) -> dict[str, Any]:
    groups: dict[str, dict[str, list[tuple[dict[str, Any], dict[str, Any]]]]] = {}
    for job, r in zip(jobs, results):
        g = job.get("suite", "fixed")
        groups.setdefault(g, {}).setdefault(job["controller"], []).append((job, r))
    out: dict[str, Any] = {}
    for g, per in groups.items():
        out[g] = {
            "aggregate": {c: aggregate([r for _, r in rows]) for c, rows in per.items()},
            "cost": {c: cost_summary([r for _, r in rows]) for c, rows in per.items()},
            "conditions": {c: {job["id"]: r for job, r in rows} for c, rows in per.items()},
        }
    return out


def markdown(summary: dict[str, Any], meta: dict[str, Any]) -> str:
    lines = ["# MPC and MPC-oracle on the suites", "", f"Command: `{meta['command']}`  ",
             f"Machine: {meta['machine']}; wall time {meta['wall_s']:.0f} s for {meta['episodes']} episodes "
             f"({meta['workers']} workers), load average at the end {meta['load_average']}", ""]
    for g, s in summary["groups"].items():
        lines += [f"## {g}", "", "| controller | " + " | ".join(AGGREGATE_KEYS) + " |",
                  "|---" * (len(AGGREGATE_KEYS) + 1) + "|"]
        for c, a in s["aggregate"].items():
            lines.append(f"| {c} | " + " | ".join(f"{a[k]:.3g}" for k in AGGREGATE_KEYS) + " |")
        cost = {c: v for c, v in s["cost"].items() if v}
        if cost:
            lines += ["", "| controller | solve ms median (CPU) | p99 median (CPU) | worst p99 (CPU) | "
                      "worst max (CPU) | fallbacks | unconverged | sweeps mean / max |", "|---" * 8 + "|"]
            for c, v in cost.items():
                lines.append(
                    f"| {c} | {v['solve_ms_median']:.3f} ({v['solve_cpu_ms_median']:.3f}) | "
                    f"{v['solve_ms_p99_median']:.3f} ({v['solve_cpu_ms_p99_median']:.3f}) | "
                    f"{v['solve_ms_p99_worst']:.3f} ({v['solve_cpu_ms_p99_worst']:.3f}) | "
                    f"{v['solve_ms_max_worst']:.1f} ({v['solve_cpu_ms_max_worst']:.1f}) | {v['fallbacks']} | "
                    f"{100 * v['not_converged_fraction']:.2f} % | "
                    f"{v['sweeps_mean']:.2f} / {v['sweeps_max']:.0f} |")
        lines.append("")
    lines += ["Solve time: the estimator, the linearisation and the QP of one period with the Python call, "
              "per episode (median, p99, max over its periods), then over episodes; wall time and (in "
              "brackets) the thread's CPU time, which leaves out the waits of a loaded machine. Az [m] over "
              "the steady window (2-10 s), scored as `agents.evaluation.suite_result`.", ""]
    return "\n".join(lines)


JOB = "mpc_suites"
ENTRIES = ("summary.json", "summary.md", "sensitivity.json", "sensitivity.md", "bank_design.json",
           "bank_design.md", "episodes")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--suite", action="append", choices=SUITES, default=None)
    ap.add_argument("--controller", action="append", default=None)
    ap.add_argument("--fixed", action="store_true", help="also the fixed trajectories, seeds 10000-10004")
    ap.add_argument("--limit", type=int, default=None, help="the first N conditions of each suite")
    ap.add_argument("--cache", default=None, help="per-episode results (default OUT/episodes)")
    ap.add_argument("--overwrite", action="store_true", help="delete another job's output in --out first")
    ap.add_argument("--sensitivity", action="store_true", help="the design battery instead of the suites")
    ap.add_argument("--draws", action="store_true",
                    help="MPC-adaptive's design check on fresh family draws instead of the suites")
    add_backend_arguments(ap)
    a = ap.parse_args(argv)
    try:  # the folder is this job's (both modes write it), checked before any work
        check_folder(a.out, Owner(JOB, {}), overwrite=a.overwrite, legacy=ENTRIES, adopt_legacy=True)
    except OutputFolderError as e:
        ap.exit(2, f"{ap.prog}: error: {e}\n")
    with claim_folder(a.out, JOB, {}, overwrite=a.overwrite, legacy=ENTRIES, adopt_legacy=True):
        return _main(a, argv)


def _main(a: argparse.Namespace, argv: list[str] | None) -> int:
    if a.sensitivity:
        sensitivity(Path(a.out), backend_from_args(a))
        return 0
    if a.draws:
        bank_design(Path(a.out), backend_from_args(a))
        return 0
    suites = a.suite or list(SUITES)
    controllers = a.controller or list(CONTROLLERS)
    for c in controllers:
        make_controller(c, "example3")  # an unknown name is refused before any job
    backend: Backend = backend_from_args(a)
    jobs = _jobs(suites, controllers, a.fixed, a.limit)
    cache = Path(a.out) / "episodes" if a.cache is None else Path(a.cache)
    t0 = time.perf_counter()
    done = [0]

    def progress(job: dict[str, Any], r: dict[str, Any], reused: bool) -> None:
        done[0] += 1
        if done[0] % 20 == 0 or done[0] == len(jobs):
            print(f"{done[0]}/{len(jobs)} episodes, {time.perf_counter() - t0:.0f} s", flush=True)

    results = run_jobs(episode_job, jobs, backend, result_path=lambda j: _job_file(cache, j),
                       on_result=progress)
    wall = time.perf_counter() - t0
    meta = {"command": "python -m experiments.mpc_suites " + " ".join(sys.argv[1:] if argv is None else argv),
            "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
            "wall_s": wall, "episodes": len(jobs), "workers": backend.workers,
            "load_average": [round(x, 2) for x in os.getloadavg()], "python": sys.version.split()[0]}
    summary = {"meta": meta, "groups": summarise(jobs, results)}
    out = Path(a.out)
    atomic_write_json(out / "summary.json", summary)
    atomic_write_text(out / "summary.md", markdown(summary, meta))
    for g, s in summary["groups"].items():
        for c, agg in s["aggregate"].items():
            print(f"{g} {c}: median Az {agg['median_Az']:.3g} m, violations {agg['violation_rate']:.3f}, "
                  f"failures {agg['failure_rate']:.3f}" + (
                      f", solve median {s['cost'][c]['solve_cpu_ms_median']:.3f} ms CPU"
                      if s["cost"][c] else ""))
    print(f"wall {wall:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
