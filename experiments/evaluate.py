"""Evaluate scripted controllers and trained agents on a frozen suite of the operating envelope.

    python -m experiments.evaluate --suite envelope-v0 --controller C1 --controller PID \
        [--agent RUN_DIR ...] --out DIR [--overwrite] [--backend process|ray] [--address auto|HOST:PORT]
        [--adversary toward-bound|random|bang-bang ...] [--supervisor]

writes ``DIR/summary.json``, ``DIR/summary.md``, ``DIR/az_cdf.png`` and ``DIR/envelope_maps.png``
(C1 and PID, when evaluated). DIR belongs to one evaluation (``DIR/owner.json``, agents.output_folder):
another configuration's or job's folder is refused unless ``--overwrite``, which deletes its files.
One episode per condition, seeded with the condition's seed (its measurement noise); scripted
controllers run through the compiled batch rollouts
(:func:`agents.rollout.rollout`, bit-identical to the controller run as a policy), two at a time on
threads (the kernels release the GIL); agents through their residual environment on the condition,
one job per run directory, dispatched through ``agents.job_backend`` (``--backend process``, the
default, or ``ray``; the figures do not depend on it).

What a condition's result and the aggregates hold, and the suite runner, are library code
(:mod:`agents.suite_evaluation`); this script adds the command line, the files and the figures.

``--adversary NAME`` (repeatable) adds that adversarial agent on C1-AW (:mod:`agents.adversaries`), one
row per channel (``adversary:NAME/reference``, ``adversary:NAME/voltage``); ``--supervisor`` applies
the safety supervisor (:mod:`agents.supervisor`, its default settings) to every ``--agent`` and
``--adversary`` of the call: their rows are named ``... (supervised)`` and their results carry
``intervention_rate``, ``brake_rate``, ``mean_correction`` and the decision's cost per condition and
in the aggregate. These rows run in this process. Without either flag everything is as before.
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

from agents.adversaries import ADVERSARIES, add_rows, suite_rows
from agents.evaluation import RunEvaluator
from agents.evaluation import episode_metrics as episode_metrics
from agents.figures import write_figure
from agents.output_folder import OutputFolderError, Owner, check_folder, claim_folder
from agents.suite_evaluation import (  # re-exported: other scripts and tests import them from here
    AGGREGATE_KEYS,
    FAIL_ERROR_SCALES,
    FAIL_REFERENCE_FRACTION,
    OMEGA_BINS,
    RESULT_KEYS,
    SCRIPTED,
    SPEED_CONTROLLERS,
    START_BINS,
    agent_job,
    agent_results,
    aggregate,
    condition_result,
    is_failed,
    reference_peak,
    scenario_record,
    scripted_result,
    summary_markdown,
    time_suite_scripted,
)
from agents.suite_evaluation import evaluate_suite as _evaluate_suite
from agents.suite_evaluation import suite_result as _result
from agents.supervisor import SupervisorConfig
from agents.training import RunFileError
from hydro_env.atomic import atomic_write
from hydro_env.suites import SUITES, SuiteFileError, load, load_data

__all__ = ["AGGREGATE_KEYS", "FAIL_ERROR_SCALES", "FAIL_REFERENCE_FRACTION", "OMEGA_BINS", "RESULT_KEYS",
           "SCRIPTED", "SPEED_CONTROLLERS", "START_BINS", "_result", "agent_job", "agent_results",
           "aggregate", "condition_result", "episode_metrics", "evaluate_suite", "is_failed", "main",
           "reference_peak", "scenario_record", "scripted_result", "summary_markdown", "time_suite_scripted",
           "write_outputs"]

MAP_CONTROLLERS = ("C1", "PID")


def evaluate_suite(suite: str, controllers: list[str], agents: list[str] = (), workers: int = 2,
                   limit: int | None = None, backend: Any = None) -> dict[str, Any]:
    """:func:`agents.suite_evaluation.evaluate_suite` with the agents' jobs on ``backend`` (an
    ``agents.job_backend.Backend``; None: in this process)."""
    from agents.job_backend import run_jobs

    mapper = None if backend is None else (lambda fn, jobs: run_jobs(fn, jobs, backend))
    return _evaluate_suite(suite, controllers, agents, workers, limit, run_jobs=mapper,
                           scenarios=load(suite)[:limit], conditions=load_data(suite)["conditions"][:limit])


# ----------------------------------------------------------------------------- outputs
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
    return write_figure(fig, path, dpi=90)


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
    return write_figure(fig, path, dpi=90)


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


EVALUATE_JOB = "evaluate"
# the files an evaluation wrote before owner.json recorded its configuration
EVALUATE_ENTRIES = ("summary.json", "summary.md", "run.json", "az_cdf.png", "envelope_maps.png")


def main(argv: list[str] | None = None) -> int:
    from agents.cli_args import OutPathError, check_out_dir, int_arg, require_modules
    from agents.job_backend import add_backend_arguments, backend_from_args

    p = argparse.ArgumentParser(prog="python -m experiments.evaluate", description=__doc__.split("\n")[0])
    p.add_argument("--suite", required=True, choices=SUITES)
    p.add_argument("--controller", action="append", default=[], choices=SCRIPTED,
                   help="a scripted controller (repeatable)")
    p.add_argument("--agent", action="append", default=[], metavar="RUN_DIR",
                   help="a trained run's directory (repeatable)")
    p.add_argument("--adversary", action="append", default=[], choices=ADVERSARIES,
                   help="an adversarial agent on C1-AW, one row per channel (repeatable)")
    p.add_argument("--supervisor", action="store_true",
                   help="the safety supervisor on every --agent and --adversary")
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--overwrite", action="store_true",
                   help="delete the output of another evaluation (or job) in --out first")
    p.add_argument("--workers", type=int_arg(1, 256), default=2,
                   help="threads for the scripted rollouts, and workers for the agents' jobs")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--limit", type=int_arg(1), default=None, metavar="N",
                   help="only the suite's first N conditions (a smoke run)")
    add_backend_arguments(p, workers=None)
    args = p.parse_args(argv)
    try:
        backend = backend_from_args(args)
        if args.backend == "ray" and args.agent:  # the agents' jobs go to Ray: checked before any work
            require_modules({"ray": "--backend ray"})
    except ValueError as e:
        p.error(str(e))
    if not args.controller and not args.agent and not args.adversary:
        p.error("give at least one --controller or --agent (or --adversary)")
    if args.supervisor and not args.agent and not args.adversary:
        p.error("--supervisor supervises an --agent or an --adversary: give one")
    for run_dir in args.agent:
        if not (Path(run_dir) / "config.json").is_file():
            p.error(f"--agent {run_dir!r}: no config.json there (not a run directory)")
    try:  # every input read once here, so that a damaged one is one line, not a worker's traceback
        load(args.suite)
        for run_dir in args.agent:
            RunEvaluator(run_dir)
    except (RunFileError, SuiteFileError, FileNotFoundError, ValueError, TypeError) as e:
        p.exit(2, f"{p.prog}: error: {e}\n")
    # what the folder's files depend on (the workers and backend do not change them); checked now,
    # claimed (created, locked) only once the evaluation has its results
    owner = Owner(EVALUATE_JOB, {"suite": args.suite, "controllers": list(args.controller),
                                 "agents": [str(Path(r).resolve()) for r in args.agent],
                                 "limit": args.limit, "figures": not args.no_figures,
                                 **({"adversaries": list(args.adversary)} if args.adversary else {}),
                                 **({"supervisor": True} if args.supervisor else {})})
    try:
        out = check_out_dir(args.out, option="--out", create=False)
        check_folder(out, owner, overwrite=args.overwrite, legacy=EVALUATE_ENTRIES)
    except (OutPathError, OutputFolderError) as e:
        p.exit(2, f"{p.prog}: error: {e}\n")
    t0, c0 = time.perf_counter(), time.process_time()
    supervisor = SupervisorConfig() if args.supervisor else None
    agents = [] if supervisor is not None else args.agent  # supervised, they are suite_rows' rows
    summary = evaluate_suite(args.suite, args.controller, agents, args.workers, args.limit,
                             backend=backend if agents else None)
    if args.adversary or supervisor is not None:
        scenarios = load(args.suite)[:args.limit]
        seeds = [int(c["seed"]) for c in load_data(args.suite)["conditions"][:args.limit]]
        add_rows(summary, suite_rows(scenarios, seeds, args.agent, args.adversary, supervisor))
    load_avg = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    meta = {"command": "python -m experiments.evaluate " + " ".join(sys.argv[1:] if argv is None else argv),
            "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
            "load_average": load_avg, "machine": f"{platform.machine()}, {os.cpu_count()} CPUs",
            "python": platform.python_version(), "suite": args.suite,
            "seeds": "each condition's own (suite file)", "backend": backend.name}
    try:
        claim = claim_folder(out, owner.job, owner.identity, overwrite=args.overwrite,
                             legacy=EVALUATE_ENTRIES)
    except OutputFolderError as e:  # another process claimed it while this one evaluated
        p.exit(2, f"{p.prog}: error: {e}\n")
    with claim:
        written = write_outputs(summary, out, meta, figures=not args.no_figures)
    for n, a in summary["aggregate"].items():
        print(f"{n:>12}: median Az {a['median_Az']:.3g} m, cvar10 {a['cvar10_Az']:.3g} m, "
              f"failure rate {a['failure_rate']:.3f}, violation rate {a['violation_rate']:.3f}"
              + (f", intervention rate {a['intervention_rate']:.4f}" if "intervention_rate" in a else ""))
    print(f"wrote {', '.join(written)} to {out} in {meta['wall_s']:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
