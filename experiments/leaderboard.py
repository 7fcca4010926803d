"""One table for every controller and agent on the frozen suites, with bootstrap intervals.

    python -m experiments.leaderboard --out results/leaderboard [--only scripted | --only NAME,NAME]
        [--skip NAME,NAME] [--add NAME=SPEC ...] [--from FILE] [--limit N] [--markdown-table]

Rows (each scored on ``envelope-v0`` and ``envelope-ood-v0``, one episode per condition with the
condition's seed, by :func:`agents.evaluation.evaluate`):

- every registered scripted controller (``agents.controller.REGISTRY`` but ``zero``; its name is
  the row's); a controller with ``oracle`` in its name is given the true plant and is a reference,
  not a deployable row (kind ``oracle``: never the best scripted row);
- the scripted integral loop on C1-AW (``C1-AW + integral loop``), with the gain, time constant and
  filter of the committed ``results/integral-loop/summary.json``;
- every learned group of the committed benchmarks of :data:`BENCHMARKS` (the main benchmark
  ``results/generalization`` and the variants that entered the board; one row per group, its
  seeds' selected models, each on its own residual env: :class:`agents.evaluation.RunEvaluator`);
- ``--add NAME=SPEC`` (repeatable): SPEC is ``package.module:function`` (a callable ``act(obs) ->
  action`` on HydroServo-v0's full observation), a model ``.zip`` (SB3/SBX, the same observation),
  a run folder, or a registered controller name. Each is tried on one condition before any work,
  so a bad one is a one-line error (exit 2) with nothing written.

Which rows run: all by default; ``--only scripted`` (the rows that need no training: the scripted
controllers and the loop) or ``--only NAME,NAME`` (row names); ``--skip NAME,NAME`` leaves rows out
(e.g. a slow controller with its own budget). With ``--add`` and no ``--only``, the standard rows are
read from ``--from`` (default: the committed ``results/leaderboard/leaderboard.json``) as they are, and
only the added rows are scored; with ``--from`` otherwise, the rows of that file not scored now are kept.

Columns per suite (:mod:`agents.statistics`; a learned row pools its seeds x conditions): median,
IQM, mean and CVaR10 of Az with 95 % stratified bootstrap percentile intervals (conditions, and seeds
within each condition), failure and violation rates, win rate against C1-AW and against the best
scripted row (the deployable scripted row or loop with the lowest IQM on that suite), probability of
improvement over C1-AW with its interval, the rank, and the cost of one action (median and p99 µs of
its calls on this machine; per job, one run on one suite, then the median over the row's jobs) and,
for learned rows, the training cost from the run records. Ranks come from the IQM intervals: rows
whose intervals overlap (directly or through a chain) share a rank, so no ordering is claimed
between them (:func:`agents.statistics.shared_ranks`).

Writes ``leaderboard.json`` (complete or absent; it holds every row's per-condition scores, so the
table regenerates from it: :func:`build_board`), ``leaderboard.md``, ``intervals.png`` and
``profiles.png`` (the fraction of a row's episodes with Az at or below each value). Jobs run on the
process pool of ``agents.job_backend`` (``--workers``, 2). Every figure but the timings regenerates
bit for bit from the command.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents import statistics as st
from agents.cli_args import OutPathError, check_out_dir
from agents.controller import BASES, REGISTRY
from agents.evaluation import PolicyError, ResidualAgent, evaluate, policy_kind
from agents.figures import write_figure
from agents.integral_action import IntegralLoop
from agents.job_backend import Backend, run_jobs
from agents.output_folder import OutputFolderError, Owner, check_folder, claim_folder
from agents.suite_evaluation import scripted_action_cost, suite_conditions
from hydro_env.atomic import atomic_write_json, atomic_write_text

ROOT = Path(__file__).resolve().parent.parent
SUITES = ("envelope-v0", "envelope-ood-v0")
REFERENCE = "C1-AW"
LOOP_NAME = "C1-AW + integral loop"
LOOP_SUMMARY = ROOT / "results" / "integral-loop" / "summary.json"
BENCHMARK = ROOT / "results" / "generalization"
# the committed generalisation benchmarks whose learned groups are rows: the main one, then each
# variant that entered the board (one entry each; docs/beyond-the-loop.md for the variants)
BENCHMARKS = (BENCHMARK, ROOT / "results" / "generalization-loop-activity",
              ROOT / "results" / "generalization-loop-activity-300k",
              ROOT / "results" / "generalization-broad-300k",
              ROOT / "results" / "generalization-rate-penalty-300k",
              ROOT / "results" / "generalization-mpc-residual-150k",
              ROOT / "results" / "generalization-adaptive-mpc-residual-150k")
COMMITTED = ROOT / "results" / "leaderboard" / "leaderboard.json"
RANK_ON = "iqm_Az"
INTERVAL_STATS = {"median_Az": "median", "iqm_Az": "iqm", "mean_Az": "mean", "cvar10_Az": "cvar10"}
SCRIPTED_KINDS = ("scripted", "loop")  # deployable rows that need no training
SCHEMA = 1
SUPERVISED = " (supervised)"  # the suffix of a learned row run under the safety supervisor
# the learned groups that also enter under the reference-envelope guard (agents.reference_guard), alone
# and inside the supervisor (where its base is compiled): a deployment option of a residual, scored for the
# designs of record in turn (docs/beyond-the-loop.md); any run scores so with evaluate(..., guard=True)
GUARDED_GROUPS = ("SAC-residual-ref-on-loop-activity-300k", "SAC-residual-ref-on-loop-rate-penalty-300k",
                  "SAC-residual-ref-on-MPC-150k", "SAC-residual-ref-on-MPC-adaptive-150k")
GUARDED = " (guarded)"
GUARDED_SUPERVISED = " (guarded and supervised)"  # no comma: --only splits at commas
# learned groups that also enter guarded at a fraction K of their authority (agents.residual_scale): K
# chosen on the fresh envelope-ood draws over noise seeds, not on the suites (docs/beyond-the-loop.md)
SCALED_GROUPS = {"SAC-residual-ref-on-loop-rate-penalty-300k": 0.25}


def scaled_suffix(k: float) -> str:
    """The suffix of a learned row guarded at ``k`` times its action."""
    return f" (guarded at {k:g} authority)"


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- rows
def scripted_rows() -> list[dict[str, Any]]:
    return [{"name": n, "kind": "oracle" if "oracle" in n.lower() else "scripted", "spec": n}
            for n in REGISTRY if n != "zero"]


def loop_row() -> dict[str, Any]:
    """The integral loop with the committed study's settings (experiments.integral_loop)."""
    s = json.loads(LOOP_SUMMARY.read_text())
    return {"name": LOOP_NAME, "kind": "loop", "spec": "integral loop",
            "loop": {"gain": float(s["gain"]), "tau_s": float(s["meta"]["tau_s"]),
                     "filter_hz": float(s["meta"]["filter_hz"]), "base": s["base"]}}


def learned_rows() -> list[dict[str, Any]]:
    """One row per group of each benchmark of :data:`BENCHMARKS`, its runs in seed order."""
    rows = []
    for bench in BENCHMARKS:
        summary = json.loads((bench / "summary.json").read_text())
        for group, runs in summary["runs"].items():
            dirs = [str((bench / r).relative_to(ROOT)) for r in runs]
            rows.append({"name": group, "kind": "learned", "spec": str(bench.relative_to(ROOT)),
                         "runs": dirs, "training": training_cost(dirs)})
    plain = list(rows)
    # the same agents under the safety supervisor (agents.supervisor, its default settings), where it
    # can predict: on a compiled base (not on the MPC, a Python object)
    rows += [{**r, "name": f"{r['name']}{SUPERVISED}", "supervised": True} for r in plain
             if supervisable(r["runs"][0])]
    for r in plain:  # and under the guard (its default settings), without and with the supervisor
        if r["name"] in GUARDED_GROUPS:
            rows.append({**r, "name": f"{r['name']}{GUARDED}", "guarded": True})
            if supervisable(r["runs"][0]):
                rows.append({**r, "name": f"{r['name']}{GUARDED_SUPERVISED}", "guarded": True,
                             "supervised": True})
        if r["name"] in SCALED_GROUPS:
            k = SCALED_GROUPS[r["name"]]
            rows.append({**r, "name": f"{r['name']}{scaled_suffix(k)}", "guarded": True, "scale": k})
    return rows


def supervisable(run_dir: str) -> bool:
    """Whether a run's agent can be scored under the safety supervisor: pure SAC, or a residual on
    a compiled base (agents.controller.BASES), whose law the supervisor's prediction runs."""
    cfg = json.loads((ROOT / run_dir / "config.json").read_text())
    return cfg["channel"] == "none" or cfg["hyperparameters"].get("base_controller", "C1") in BASES


def training_cost(run_dirs: list[str]) -> dict[str, Any]:
    """Agent steps per seed, training wall time [s] (mean per seed and total) and backend, from the
    runs' config.json and job_result.json."""
    steps, walls, algos = [], [], set()
    for d in run_dirs:
        cfg = json.loads((ROOT / d / "config.json").read_text())
        steps.append(int(cfg["timesteps"]))
        algos.add(cfg["hyperparameters"].get("algo", "sb3"))
        jr = ROOT / d / "job_result.json"
        if jr.is_file():
            walls.append(float(json.loads(jr.read_text())["train_s"]))
    return {"agent_steps_per_seed": steps[0] if len(set(steps)) == 1 else steps, "seeds": len(run_dirs),
            "train_wall_s_mean": float(np.mean(walls)) if walls else None,
            "train_wall_s_total": float(np.sum(walls)) if walls else None,
            "backend": "/".join(sorted(algos))}


def standard_rows() -> list[dict[str, Any]]:
    return [*scripted_rows(), loop_row(), *learned_rows()]


def parse_add(spec: str) -> tuple[str, str]:
    name, sep, value = spec.partition("=")
    if not sep or not name.strip() or not value.strip():
        raise PolicyError(f"--add {spec!r}: expected NAME=SPEC")
    return name.strip(), value.strip()


def user_row(name: str, spec: str) -> dict[str, Any]:
    kind = policy_kind(spec)  # refuses what is none of the accepted kinds
    return {"name": name, "kind": "user", "spec": spec, "policy_kind": kind}


# ----------------------------------------------------------------------------- jobs
def _policy(job: dict[str, Any]) -> Any:
    if job["kind"] == "loop":
        from agents.sac import loop_config

        lp = job["loop"]
        cfg = loop_config(lp["base"], lp["tau_s"], lp["filter_hz"])  # experiments.integral_loop's env
        return ResidualAgent(make_policy=IntegralLoop(lp["gain"]).policy, config=cfg)
    if job["kind"] == "learned":
        return str(ROOT / job["run_dir"])
    return job["spec"]


def score_job(job: dict[str, Any]) -> dict[str, Any]:
    """One row's run on one suite (a backend job): per condition Az, failed, violated; the action
    cost; the wall time."""
    t0 = time.perf_counter()
    scripted = job["kind"] in ("scripted", "oracle") or (job["kind"] == "user" and job["spec"] in REGISTRY)
    s = evaluate(_policy(job), job["suite"], name=job["row"], limit=job["limit"], time_actions=not scripted,
                 supervisor=bool(job.get("supervised")), guard=bool(job.get("guarded")),
                 scale=float(job.get("scale", 1.0)))
    res = [c["results"][job["row"]] for c in s["conditions"]]
    supervision = {} if not job.get("supervised") else {
        "intervention_rate": [float(r["intervention_rate"]) for r in res]}
    if job.get("guarded"):  # the guard's mean weight over each episode's agent steps
        supervision["guard_weight_mean"] = [float(r["guard_weight_mean"]) for r in res]
    cost = s["action_cost"]
    if scripted:
        scs, conds = suite_conditions(job["suite"], 1)
        cost = scripted_action_cost(job["spec"], scs[0], int(conds[0]["seed"]))
    return {"Az": [float(r["Az"]) for r in res], "failed": [int(r["failed"]) for r in res],
            "violated": [int(r["violated"]) for r in res], "ids": [c["id"] for c in s["conditions"]],
            "action_cost": cost, "wall_s": time.perf_counter() - t0, **supervision}


def jobs_for(rows: list[dict[str, Any]], limit: int | None) -> list[dict[str, Any]]:
    jobs = []
    for row in rows:
        runs = row.get("runs") or [None]
        for suite in SUITES:
            for i, run_dir in enumerate(runs):
                jobs.append({"row": row["name"], "kind": row["kind"], "spec": row["spec"],
                             "loop": row.get("loop"), "run_dir": run_dir, "run": i, "suite": suite,
                             "limit": limit, "supervised": bool(row.get("supervised")),
                             "guarded": bool(row.get("guarded")), "scale": float(row.get("scale", 1.0))})
    # the learned runs (the longest) first, so that the two workers end together
    return sorted(jobs, key=lambda j: j["kind"] != "learned")


def score_rows(rows: list[dict[str, Any]], limit: int | None, workers: int) -> dict[str, Any]:
    """Every row's scores per suite: {name: {suite: {"Az": runs x conditions, ...}}}."""
    jobs = jobs_for(rows, limit)
    done = [0]
    t0 = time.perf_counter()

    def progress(job: dict[str, Any], result: dict[str, Any], reused: bool) -> None:
        done[0] += 1
        run = f" seed {job['run']}" if job["run_dir"] else ""
        log(f"[{done[0]}/{len(jobs)}] {job['row']}{run} on {job['suite']}: {result['wall_s']:.1f} s "
            f"(elapsed {time.perf_counter() - t0:.0f} s)")

    log(f"leaderboard: {len(rows)} rows, {len(jobs)} jobs on {workers} workers")
    results = run_jobs(score_job, jobs, Backend("process", workers=workers), on_result=progress)
    out: dict[str, Any] = {}
    for job, r in zip(jobs, results):
        per = out.setdefault(job["row"], {}).setdefault(job["suite"], {})
        per.setdefault("runs", {})[job["run"]] = r
    scores: dict[str, Any] = {}
    for name, suites in out.items():
        scores[name] = {}
        for suite, per in suites.items():
            runs = [per["runs"][i] for i in sorted(per["runs"])]
            scores[name][suite] = {
                "ids": runs[0]["ids"], "Az": [r["Az"] for r in runs], "failed": [r["failed"] for r in runs],
                "violated": [r["violated"] for r in runs],
                "action_cost": _combine_costs([r["action_cost"] for r in runs]),
                **{k: [r[k] for r in runs] for k in ("intervention_rate", "guard_weight_mean")
                   if k in runs[0]}}
    return scores


def _combine_costs(costs: list[dict[str, Any] | None]) -> dict[str, Any] | None:
    costs = [c for c in costs if c and c.get("n")]
    if not costs:
        return None
    return {"median_us": float(np.median([c["median_us"] for c in costs])),
            "p99_us": float(np.median([c["p99_us"] for c in costs])), "n": int(sum(c["n"] for c in costs)),
            "jobs": len(costs)}


# ----------------------------------------------------------------------------- the table
def _interval(scores: np.ndarray, stat: str, cfg: dict[str, Any]) -> dict[str, Any]:
    return st.point_and_ci(scores, stat, reps=cfg["reps"], seed=cfg["seed"], confidence=cfg["confidence"])


def suite_stats(rows: list[dict[str, Any]], suite: str, cfg: dict[str, Any]) -> None:
    """Fill ``row["stats"][suite]`` for every row holding scores on ``suite``."""
    have = [r for r in rows if suite in r["scores"]]
    az = {r["name"]: np.array(r["scores"][suite]["Az"], dtype=float) for r in have}
    for r in have:
        sc = r["scores"][suite]
        r.setdefault("stats", {})[suite] = {
            **{k: _interval(az[r["name"]], s, cfg) for k, s in INTERVAL_STATS.items()},
            "failure_rate": float(np.mean(sc["failed"])), "violation_rate": float(np.mean(sc["violated"])),
            "conditions": len(sc["ids"]), "runs": len(sc["Az"]),
            # the fraction of agent steps the supervisor changed, over runs and conditions
            "intervention_rate": (float(np.mean(sc["intervention_rate"])) if "intervention_rate" in sc
                                  else None)}
    deployable = [r for r in have if r["kind"] in SCRIPTED_KINDS]
    best = min(deployable, key=lambda r: (r["stats"][suite][RANK_ON]["value"], r["name"]), default=None)
    ref = az.get(REFERENCE)
    for r in have:
        s = r["stats"][suite]
        x = az[r["name"]]
        s["best_scripted"] = None if best is None else best["name"]
        s["win_rate_vs_best_scripted"] = None if best is None else st.win_rate(x, az[best["name"]])
        if ref is None:
            s["win_rate_vs_reference"] = s["p_improvement_vs_reference"] = None
            continue
        s["win_rate_vs_reference"] = st.win_rate(x, ref)
        lo, hi = st.probability_of_improvement_ci(x, ref, reps=cfg["reps"], seed=cfg["seed"],
                                                  confidence=cfg["confidence"])
        s["p_improvement_vs_reference"] = {"value": st.probability_of_improvement(x, ref), "ci": [lo, hi]}
    ranks = st.shared_ranks([tuple(r["stats"][suite][RANK_ON]["ci"]) for r in have])
    for r, k in zip(have, ranks):
        r["stats"][suite]["rank"] = k


def build_board(rows: list[dict[str, Any]], cfg: dict[str, Any] | None = None) -> dict[str, Any]:
    """The leaderboard from the rows' scores (deterministic: the same scores give the same board)."""
    cfg = dict(cfg or {"reps": st.DEFAULT_REPS, "seed": st.DEFAULT_SEED, "confidence": st.DEFAULT_CONFIDENCE,
                       "rank_on": RANK_ON})
    rows = [{k: v for k, v in r.items() if k != "stats"} for r in rows]
    suites = [s for s in SUITES if any(s in r["scores"] for r in rows)]
    ids = {}
    for s in suites:
        for r in rows:
            if s in r["scores"]:
                got = r["scores"][s]["ids"]
                if ids.setdefault(s, got) != got:
                    raise ValueError(f"row {r['name']!r} on {s} was scored on other conditions than the "
                                     "table's (a --limit mismatch with --from?)")
        suite_stats(rows, s, cfg)
    first = suites[0] if suites else None

    def order(r: dict[str, Any]) -> tuple:
        s = r.get("stats", {}).get(first)
        return (s["rank"], s[RANK_ON]["value"], r["name"]) if s else (math.inf, math.inf, r["name"])

    rows.sort(key=order)
    return {"schema": SCHEMA, "suites": suites, "conditions": ids, "reference": REFERENCE,
            "statistics": cfg, "rows": rows}


# ----------------------------------------------------------------------------- outputs
def _g(x: float | None, fmt: str = ".3g") -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def _ci(v: dict[str, Any] | None, fmt: str = ".3g") -> str:
    if v is None:
        return "-"
    return f"{_g(v['value'], fmt)} [{_g(v['ci'][0], fmt)}, {_g(v['ci'][1], fmt)}]"


def _cost(c: dict[str, Any] | None) -> str:
    return "-" if not c else f"{c['median_us']:.3g} ({c['p99_us']:.3g})"


def _training(t: dict[str, Any] | None) -> str:
    if not t:
        return "-"
    wall = "-" if t["train_wall_s_mean"] is None else f"{t['train_wall_s_mean']:.0f} s"
    return f"{t['agent_steps_per_seed']} steps x {t['seeds']} seeds, {wall} per seed, {t['backend']}"


def _kind(r: dict[str, Any]) -> str:
    seeds = len(r.get("runs", []))
    names = {"oracle": "oracle (true plant: a reference)", "learned": f"learned ({seeds} seeds)",
             "loop": "scripted loop", "user": f"added ({r.get('policy_kind', 'user')})"}
    return names.get(r["kind"], r["kind"])


def suite_table(board: dict[str, Any], suite: str) -> list[str]:
    lines = ["| rank | row | kind | median Az (m) | IQM Az (m) | mean Az (m) | CVaR10 Az (m) | "
             "failure rate | violation rate | win rate vs C1-AW | win rate vs best scripted | "
             "P(improvement) over C1-AW | µs per action, median (p99) | supervisor intervention rate |",
             "|---" * 14 + "|"]
    for r in board["rows"]:
        s = r.get("stats", {}).get(suite)
        if s is None:
            continue
        cost = r["scores"][suite].get("action_cost")
        lines.append(f"| {s['rank']} | {r['name']} | {_kind(r)} | {_ci(s['median_Az'])} | "
                     f"{_ci(s['iqm_Az'])} | {_ci(s['mean_Az'])} | {_ci(s['cvar10_Az'])} | "
                     f"{s['failure_rate']:.3f} | "
                     f"{s['violation_rate']:.3f} | {_g(s['win_rate_vs_reference'], '.3f')} | "
                     f"{_g(s['win_rate_vs_best_scripted'], '.3f')} | "
                     f"{_ci(s['p_improvement_vs_reference'], '.3f')} | {_cost(cost)} | "
                     f"{_g(s.get('intervention_rate'), '.4f')} |")
    return lines


def readme_table(board: dict[str, Any]) -> str:
    """The README's block: per row the rank, IQM Az with its interval, median Az, violation rate
    and P(improvement) over C1-AW on each suite, and the cost of one action."""
    head = "| row | kind |"
    sep = "|---|---|"
    for s in board["suites"]:
        head += (f" rank on {s} | IQM Az (m), 95 % CI | median Az (m) | violation rate | "
                 "P(improvement) over C1-AW |")
        sep += "---|---|---|---|---|"
    head += " µs per action (p99) |"
    sep += "---|"
    caption = ("Generated from `results/leaderboard/leaderboard.json` by `python -m experiments.leaderboard "
               "--markdown-table` (`results/leaderboard/leaderboard.md` has every column). Az [m], lower is "
               "better; 95 % stratified bootstrap intervals; rows that share a rank have overlapping IQM "
               "intervals (no ordering claimed); learned rows pool their training seeds x conditions.")
    lines = [caption, "", head, sep]
    for r in board["rows"]:
        cells = f"| {r['name']} | {_kind(r)} |"
        cost = None
        for s in board["suites"]:
            x = r.get("stats", {}).get(s)
            if x is None:
                cells += " - | - | - | - | - |"
                continue
            cost = cost or r["scores"][s].get("action_cost")
            pi = x["p_improvement_vs_reference"]
            cells += (f" {x['rank']} | {_ci(x['iqm_Az'])} | {_g(x['median_Az']['value'])} | "
                      f"{x['violation_rate']:.3f} | {_g(pi and pi['value'], '.2f')} |")
        lines.append(cells + f" {_cost(cost)} |")
    return "\n".join(lines) + "\n"


def markdown(board: dict[str, Any], meta: dict[str, Any]) -> str:
    cfg = board["statistics"]
    lines = ["# Leaderboard", "", f"`{meta['command']}`: {meta['wall_s']:.0f} s on {meta['machine']} "
             f"(load average at the end {meta['load_average']}).", "",
             f"Intervals: {100 * cfg['confidence']:.0f} % stratified bootstrap percentile intervals, "
             f"{cfg['reps']} replicates, seed {cfg['seed']} (agents.statistics: conditions, and each learned "
             "row's seeds within each condition). Ranks from the IQM intervals: rows whose intervals overlap "
             "share a rank (no ordering is claimed between them). Learned rows pool their seeds x "
             "conditions; their win rates are over seeds and conditions. Az [m] over the steady window; "
             "lower is better. µs per action: the wall time of one call on this machine (a scripted "
             "controller called from Python; a learned agent's predict), not reproducible bit for bit.", ""]
    for s in board["suites"]:
        n = len(board["conditions"][s])
        best = next((r["stats"][s]["best_scripted"] for r in board["rows"] if s in r.get("stats", {})), None)
        lines += [f"## {s} ({n} conditions; best scripted row: {best})", "", *suite_table(board, s), ""]
    lines += ["## Training cost of the learned rows", "", "| row | training |", "|---|---|"]
    for r in board["rows"]:
        if r.get("training"):
            lines.append(f"| {r['name']} | {_training(r['training'])} |")
    lines += ["", "## Sources", "", "| row | source |", "|---|---|"]
    for r in board["rows"]:
        src = ", ".join(r["runs"]) if r.get("runs") else (
            f"gain {r['loop']['gain']:g}, tau {r['loop']['tau_s']:g} s, filter {r['loop']['filter_hz']:g} Hz "
            "(results/integral-loop)" if r.get("loop") else r["spec"])
        lines.append(f"| {r['name']} | {src} |")
    return "\n".join(lines) + "\n"


def plot_intervals(board: dict[str, Any], path: Path) -> str:
    """rliable's interval plot: per suite and statistic, each row's point and 95 % interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stats = ("median_Az", "iqm_Az", "mean_Az")
    height = 0.7 * len(board["rows"]) + 2
    fig, axes = plt.subplots(len(board["suites"]), len(stats), figsize=(11, height), squeeze=False)
    for i, s in enumerate(board["suites"]):
        rows = [r for r in board["rows"] if s in r.get("stats", {})]
        for j, k in enumerate(stats):
            ax = axes[i, j]
            for y, r in enumerate(rows):
                v = r["stats"][s][k]
                ax.plot(v["ci"], [y, y], lw=5, alpha=0.6, color=f"C{y % 10}")
                ax.plot([v["value"]], [y], "k|", ms=10)
            ax.set_yticks(range(len(rows)))
            ax.set_yticklabels([r["name"] for r in rows] if j == 0 else [], fontsize=7)
            ax.invert_yaxis()
            ax.set_xscale("log")
            ax.grid(alpha=0.3, axis="x")
            ax.set_title(f"{s}: {k.replace('_Az', '')} Az (m)", fontsize=9)
    fig.tight_layout()
    return write_figure(fig, path, dpi=80)


def plot_profiles(board: dict[str, Any], path: Path) -> str:
    """Performance profiles: the fraction of a row's episodes (seeds x conditions) with Az <= tau."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(board["suites"]), figsize=(11, 4), squeeze=False)
    for j, s in enumerate(board["suites"]):
        ax = axes[0, j]
        for y, r in enumerate(r for r in board["rows"] if s in r.get("stats", {})):
            az = np.sort(np.ravel(r["scores"][s]["Az"]))
            ax.step(az, np.arange(1, az.size + 1) / az.size, where="post", label=r["name"],
                    color=f"C{y % 10}", ls="--" if r["kind"] in ("learned", "user") else "-")
        ax.set_xscale("log")
        ax.set_xlabel("Az over the steady window (m)")
        ax.set_ylabel("fraction of episodes with Az <= x")
        ax.set_ylim(0.0, 1.02)
        ax.set_title(f"{s}: performance profiles", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    fig.tight_layout()
    return write_figure(fig, path, dpi=80)


# what a leaderboard folder holds (a folder of an earlier version, without owner.json, is adopted)
LEADERBOARD_ENTRIES = ("leaderboard.json", "leaderboard.md", "intervals.png", "profiles.png")


def write_outputs(board: dict[str, Any], out: Path, meta: dict[str, Any], figures: bool = True) -> list[str]:
    board = {**board, "meta": meta}
    atomic_write_json(out / "leaderboard.json", board)
    atomic_write_text(out / "leaderboard.md", markdown(board, meta))
    written = ["leaderboard.json", "leaderboard.md"]
    if figures:
        written += [plot_intervals(board, out / "intervals.png"), plot_profiles(board, out / "profiles.png")]
    return written


# ----------------------------------------------------------------------------- command line
def select_rows(rows: list[dict[str, Any]], only: str | None, skip: str | None) -> list[dict[str, Any]]:
    names = [r["name"] for r in rows]
    chosen = rows
    if only is not None:
        if only == "scripted":
            chosen = [r for r in rows if r["kind"] in ("scripted", "oracle", "loop")]
        else:
            want = [n.strip() for n in only.split(",") if n.strip()]
            unknown = [n for n in want if n not in names]
            if unknown or not want:
                raise PolicyError(f"--only {only!r}: unknown row(s) {unknown}; the rows are 'scripted' or "
                                  f"names of {names}")
            chosen = [r for r in rows if r["name"] in want]
    if skip is not None:
        drop = [n.strip() for n in skip.split(",") if n.strip()]
        unknown = [n for n in drop if n not in names]
        if unknown:
            raise PolicyError(f"--skip {skip!r}: unknown row(s) {unknown}; the rows are {names}")
        chosen = [r for r in chosen if r["name"] not in drop]
    return chosen


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.leaderboard", description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=None,
                    help="the output folder (required unless --markdown-table)")
    ap.add_argument("--only", default=None, help="'scripted' or NAME,NAME,...: only these standard rows")
    ap.add_argument("--skip", default=None, help="NAME,NAME,...: leave these standard rows out")
    ap.add_argument("--add", action="append", default=[], metavar="NAME=SPEC",
                    help="a user's row: SPEC = package.module:function | model .zip | run folder | "
                    "controller name")
    ap.add_argument("--from", dest="from_file", type=Path, default=None,
                    help="a leaderboard.json whose rows not scored now are kept as they are")
    ap.add_argument("--limit", type=int, default=None, metavar="N", help="each suite's first N conditions")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--overwrite", action="store_true",
                    help="delete another job's or another --limit's output in --out first")
    ap.add_argument("--markdown-table", action="store_true",
                    help="print the README block (from --from, default the committed board, when nothing is "
                         "scored; else from the new board)")
    a = ap.parse_args(argv)

    def fail(msg: str) -> int:
        log(f"leaderboard: error: {msg}")
        return 2

    if a.limit is not None and a.limit < 1:
        return fail(f"--limit {a.limit} is outside the allowed range [1, inf)")
    if a.workers < 1:
        return fail(f"--workers {a.workers} is outside the allowed range [1, inf)")
    if a.out is None and not a.markdown_table:
        return fail("--out is required (or --markdown-table alone, to print the README block)")
    if a.out is None:  # print the committed (or --from) board's README block
        src = a.from_file or COMMITTED
        if not src.is_file():
            return fail(f"--from {str(src)!r} does not exist")
        print(readme_table(json.loads(src.read_text())), end="")
        return 0
    try:
        out = check_out_dir(a.out, option="--out", create=False)
        # a board is one set of conditions (--limit); rows enter and leave it through --from/--only
        owner = Owner("leaderboard", {"limit": a.limit})
        check_folder(out, owner, overwrite=a.overwrite, legacy=LEADERBOARD_ENTRIES, adopt_legacy=True)
        rows_all = standard_rows()
        added = [user_row(*parse_add(s)) for s in a.add]
        names = [r["name"] for r in rows_all]
        for r in added:
            if r["name"] in names:
                raise PolicyError(f"--add {r['name']}=...: the name is taken by a standard row or another "
                                  "--add")
            names.append(r["name"])
        for r in added:  # one condition each before any work: a bad policy fails here, nothing written
            evaluate(r["spec"], SUITES[0], name=r["name"], limit=1, time_actions=False)
        keep: list[dict[str, Any]] = []
        src = a.from_file if a.from_file is not None else (COMMITTED if added and a.only is None else None)
        if added and a.only is None:
            rows = []
        else:
            rows = select_rows(rows_all, a.only, a.skip)
        if src is not None:
            if not src.is_file():
                raise PolicyError(f"--from {str(src)!r} does not exist (build the board first, or give "
                                  "--only)")
            scored = {r["name"] for r in [*rows, *added]}
            kept_board = json.loads(src.read_text())
            keep = [r for r in kept_board["rows"] if r["name"] not in scored]
            for suite, ids in kept_board["conditions"].items():
                want = [c["id"] for c in suite_conditions(suite, a.limit)[1]]
                if keep and ids != want:
                    raise PolicyError(f"--from {str(src)!r} holds {len(ids)} conditions of {suite}, this run "
                                      f"scores {len(want)} (--limit {a.limit}): the rows would not compare")
    except (OutPathError, OutputFolderError, PolicyError, ValueError, OSError) as e:
        return fail(str(e).splitlines()[0] if str(e) else type(e).__name__)
    todo = [*rows, *added]
    if not todo:
        return fail("no rows to score (--only/--skip left none)")
    t0, c0 = time.perf_counter(), time.process_time()
    scores = score_rows(todo, a.limit, a.workers)
    for r in todo:
        r["scores"] = scores[r["name"]]
    board = build_board([*keep, *todo])
    args = sys.argv[1:] if argv is None else argv
    meta = {"command": "python -m experiments.leaderboard " + shlex.join(args),
            "wall_s": time.perf_counter() - t0, "driver_cpu_s": time.process_time() - c0,
            "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.platform()}",
            "python": platform.python_version(), "workers": a.workers, "limit": a.limit,
            "load_average": [round(x, 2) for x in os.getloadavg()] if hasattr(os, "getloadavg") else None,
            "scored_now": [r["name"] for r in todo], "kept_from": None if src is None else str(src)}
    try:
        claim = claim_folder(out, owner.job, owner.identity, overwrite=a.overwrite,
                             legacy=LEADERBOARD_ENTRIES, adopt_legacy=True)
    except OutputFolderError as e:  # another process claimed it while this one scored
        return fail(str(e))
    with claim:
        written = write_outputs(board, out, meta, figures=not a.no_figures)
    log(f"wrote {', '.join(written)} to {out} in {meta['wall_s']:.1f} s")
    if a.markdown_table:
        print(readme_table(board), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
