"""The scripted integral loop on C1-AW (agents.integral_action) on the envelope suites.

    python -m experiments.integral_loop --out results/integral-loop

1. The environment is the learned residuals' (``sac-residual-ref`` on C1-AW, deployable observation)
   with the error-history feature (``--tau``, 1 s) and the channel's filter at ``--filter-hz`` (5 Hz).
2. The gain k is chosen on ``--tune-draws`` draws of the training family ``envelope-random`` (seeds
   TUNE_SEED0 + i, neither the suites' nor the training runs'): the gain of ``--gains`` with the lowest
   median Az there. The suites are not looked at until then.
3. That gain, and C1-AW alone (a = 0 on the same env: C1-AW bit for bit), on every condition of
   ``envelope-v0`` and ``envelope-ood-v0`` (each with its own seed) and on the fixed trajectories
   (evaluation seeds 10_000 + i).

Writes ``summary.json`` (the tuning table, each suite's aggregate with the figures of
experiments.generalization, the per-condition Az, the worst ratio to C1-AW, the fixed trajectories)
and ``summary.md``, each complete or absent. About 1 minute on one core.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.cli_args import OutPathError, check_out_dir
from agents.evaluation import evaluate_policy
from agents.integral_action import IntegralLoop
from agents.output_folder import OutputFolderError, Owner, check_folder, claim_folder
from agents.sac import loop_config
from agents.suite_evaluation import EVAL_SEED0, aggregate_one, condition_result
from agents.training import residual_env
from hydro_env.atomic import atomic_write_json, atomic_write_text
from hydro_env.scenarios import make_scenario
from hydro_env.suites import load, load_data

TUNE_SEED0 = 30_000
FAMILY = "envelope-random"
SUITES = ("envelope-v0", "envelope-ood-v0")
FIXED = ("mismatch", "example3")
BASE = "C1-AW"
NAME = "C1-AW + integral loop"


def _pair(env, gain: float, seeds: list[int]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(C1-AW alone, the loop) on env, one episode per seed."""
    return evaluate_policy(env, None, seeds), evaluate_policy(env, IntegralLoop(gain).policy(env), seeds)


def tune(cfg: Any, gains: list[float], n_draws: int) -> dict[str, Any]:
    """The median Az of each gain on n_draws draws of the training family; the best gain."""
    env = residual_env("sac-residual-ref", None, cfg, family=FAMILY)
    seeds = [TUNE_SEED0 + i for i in range(n_draws)]
    base = np.median([m["Az"] for m in evaluate_policy(env, None, seeds)])
    table = {}
    for g in gains:
        az = [m["Az"] for m in evaluate_policy(env, IntegralLoop(g).policy(env), seeds)]
        med = float(np.median(az))
        table[repr(float(g))] = {"median_Az": med, "vs_base": med / base - 1}
    env.close()
    best = min(gains, key=lambda g: table[repr(float(g))]["median_Az"])
    return {"family": FAMILY, "seeds": [seeds[0], seeds[-1]], "base_median_Az": float(base),
            "gains": table, "best_gain": float(best)}


def suite_figures(cfg: Any, gain: float, suite: str, limit: int | None = None) -> dict[str, Any]:
    base_res, loop_res, rows = [], [], []
    for sc, c in list(zip(load(suite), load_data(suite)["conditions"]))[:limit]:
        env = residual_env("sac-residual-ref", sc, cfg)
        (b,), (lp,) = _pair(env, gain, [int(c["seed"])])
        env.close()
        base_res.append(condition_result(b, sc))
        loop_res.append(condition_result(lp, sc))
        rows.append({"condition": sc.name, "Az": {BASE: b["Az"], NAME: lp["Az"]},
                     "violated": {BASE: bool(b["violated"]), NAME: bool(lp["violated"])}})
    ratio = np.array([lp["Az"] / b["Az"] for b, lp in zip(base_res, loop_res)])
    agg = {BASE: aggregate_one(base_res, None), NAME: aggregate_one(loop_res, base_res)}
    agg[NAME]["median_vs_base"] = agg[NAME]["median_Az"] / agg[BASE]["median_Az"] - 1
    agg[NAME]["worst_ratio"] = float(ratio.max())
    beyond = [r["condition"] for r in rows if r["violated"][NAME] and not r["violated"][BASE]]
    return {"aggregate": agg, "conditions": rows, "violations_beyond_base": beyond}


def fixed_figures(cfg: Any, gain: float, n_seeds: int) -> dict[str, Any]:
    out = {}
    seeds = [EVAL_SEED0 + i for i in range(n_seeds)]
    for s in FIXED:
        env = residual_env("sac-residual-ref", make_scenario(s), cfg)
        b, lp = _pair(env, gain, seeds)
        env.close()
        out[s] = {BASE: float(np.mean([m["Az"] for m in b])), NAME: float(np.mean([m["Az"] for m in lp])),
                  "violations": int(sum(m["violated"] for m in lp)), "seeds": seeds}
    return out


def markdown(summary: dict[str, Any]) -> str:
    t, m = summary["tuning"], summary["meta"]
    lines = [f"# {NAME} on the envelope suites", "",
             f"`{m['command']}`; {m['wall_s']:.0f} s on {m['machine']}.", "",
             f"Integral loop a = clip(-k m) on C1-AW's reference channel (agents/integral_action.py): "
             f"m = the leaky mean of the observed log-error over tau = {m['tau_s']} s, channel filter "
             f"{m['filter_hz']} Hz. k chosen on {t['seeds'][1] - t['seeds'][0] + 1} draws of "
             f"`{t['family']}` (seeds {t['seeds'][0]}..{t['seeds'][1]}), not on the suites.", "",
             "| k | median Az on the tuning draws (m) | vs C1-AW |", "|---|---|---|"]
    for g, r in t["gains"].items():
        mark = " (chosen)" if float(g) == t["best_gain"] else ""
        lines.append(f"| {float(g):g}{mark} | {r['median_Az']:.3g} | {100 * r['vs_base']:+.1f} % |")
    for suite, s in summary["suites"].items():
        b, lp = s["aggregate"][BASE], s["aggregate"][NAME]
        lines += ["", f"## {suite} ({len(s['conditions'])} conditions)", "",
                  "| controller | median Az (m) | IQM Az (m) | CVaR10 Az (m) | failure rate | "
                  "violation rate | win rate vs C1-AW | worst Az ratio to C1-AW |",
                  "|---|---|---|---|---|---|---|---|",
                  f"| {BASE} | {b['median_Az']:.3g} | {b['iqm_Az']:.3g} | {b['cvar10_Az']:.3g} | "
                  f"{b['failure_rate']:.3f} | {b['violation_rate']:.3f} | - | - |",
                  f"| {NAME} | {lp['median_Az']:.3g} | {lp['iqm_Az']:.3g} | {lp['cvar10_Az']:.3g} | "
                  f"{lp['failure_rate']:.3f} | {lp['violation_rate']:.3f} | {lp['win_rate']:.3f} | "
                  f"{lp['worst_ratio']:.2f} |", "",
                  f"Median Az {100 * lp['median_vs_base']:+.1f} % against C1-AW. Conditions where the loop "
                  f"left the bounds and C1-AW did not: {s['violations_beyond_base'] or 'none'}."]
    lines += ["", f"## Fixed trajectories (evaluation seeds {EVAL_SEED0}..)", "",
              "| scenario | C1-AW mean Az (m) | loop mean Az (m) | violations |", "|---|---|---|---|"]
    for s, r in summary["fixed_trajectory"].items():
        lines.append(f"| {s} | {r[BASE]:.3g} | {r[NAME]:.3g} | {r['violations']} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--overwrite", action="store_true",
                    help="delete the output of another configuration (or job) in --out first")
    ap.add_argument("--gains", type=float, nargs="+", default=[1.0, 2.0, 4.0, 6.0, 8.0, 12.0])
    ap.add_argument("--tune-draws", type=int, default=32)
    ap.add_argument("--tau", type=float, default=1.0, help="the error history's time constant [s]")
    ap.add_argument("--filter-hz", type=float, default=5.0, help="the reference channel's filter [Hz]")
    ap.add_argument("--fixed-seeds", type=int, default=5)
    ap.add_argument("--suite-limit", type=int, default=None, help="only each suite's first N conditions "
                    "(a smoke run)")
    a = ap.parse_args(argv)
    if not 1 <= a.tune_draws <= 10_000:
        ap.error(f"--tune-draws = {a.tune_draws}: allowed 1..10000")
    if not 1 <= a.fixed_seeds <= 1000:
        ap.error(f"--fixed-seeds = {a.fixed_seeds}: allowed 1..1000")
    if a.suite_limit is not None and a.suite_limit < 1:
        ap.error(f"--suite-limit = {a.suite_limit}: allowed an integer >= 1")
    try:
        out = check_out_dir(a.out, option="--out", create=False)  # made once the results are there
        cfg = loop_config(BASE, a.tau, a.filter_hz)
        for g in a.gains:  # validated before any work
            IntegralLoop(g)
        owner = Owner("integral_loop", {"gains": a.gains, "tune_draws": a.tune_draws, "tau": a.tau,
                                        "filter_hz": a.filter_hz, "fixed_seeds": a.fixed_seeds,
                                        "suite_limit": a.suite_limit})
        check_folder(out, owner, overwrite=a.overwrite, legacy=("summary.json", "summary.md"))
    except (OutPathError, OutputFolderError, TypeError, ValueError) as e:
        ap.error(str(e))
    t0 = time.perf_counter()
    tuning = tune(cfg, a.gains, a.tune_draws)
    k = tuning["best_gain"]
    summary = {"name": NAME, "base": BASE, "gain": k, "tuning": tuning,
               "suites": {s: suite_figures(cfg, k, s, a.suite_limit) for s in SUITES},
               "fixed_trajectory": fixed_figures(cfg, k, a.fixed_seeds)}
    args = sys.argv[1:] if argv is None else argv
    summary["meta"] = {"command": "python -m experiments.integral_loop " + " ".join(args),
                       "wall_s": time.perf_counter() - t0, "tau_s": a.tau, "filter_hz": a.filter_hz,
                       "suite_limit": a.suite_limit,
                       "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.platform()}"}
    try:
        claim = claim_folder(out, owner.job, owner.identity, overwrite=a.overwrite,
                             legacy=("summary.json", "summary.md"))
    except OutputFolderError as e:  # another process took the folder meanwhile
        ap.exit(2, f"{ap.prog}: error: {e}\n")
    with claim:
        atomic_write_json(out / "summary.json", summary)
        atomic_write_text(out / "summary.md", markdown(summary))
    print(markdown(summary))
    return summary


if __name__ == "__main__":
    main()
