"""The safety supervisor on both frozen suites: the adversaries and the committed learned runs, with
and without it (issue 32).

    python -m experiments.supervisor_suites --out results/supervisor [--workers 2] [--limit N]
        [--skip-runs] [--runs-root results/generalization/runs]

Rows: C1-AW alone (the reference: "where C1-AW stays inside"); each adversary of agents.adversaries
on C1-AW's reference and voltage channels and on pure SAC's channel (full valve authority, C1-AW the
fallback); each committed run of the main benchmark (``runs-root/GROUP/seedK``). Every row but C1-AW
twice, without and with the supervisor (default settings). One episode per condition, seeded with
the condition's seed, as experiments.evaluate does. Each (row, suite) is one job whose result is
written atomically to ``OUT/rows/`` as it finishes, so a rerun resumes; ``OUT/summary.json`` and
``OUT/summary.md`` are rebuilt from the rows at the end (``--summarize``: from the rows alone).
``OUT`` belongs to one configuration of this job (``owner.json``: ``--limit``, ``--skip-runs``,
``--runs-root``; agents.output_folder), so a resume never mixes rows of another; it is locked while
written, and another job's or configuration's folder is refused unless ``--overwrite``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from agents.adversaries import ADVERSARIES, ADVERSARY_CHANNELS, adversary_env, make_adversary
from agents.cli_args import out_dir_arg
from agents.evaluation import RunEvaluator, condition_result, evaluate_policy, scripted_result
from agents.output_folder import OutputFolderError, Owner, check_folder, claim_folder
from agents.supervisor import STAT_KEYS, SupervisedEnv, SupervisorConfig
from hydro_env.atomic import atomic_write, atomic_write_json, atomic_write_text
from hydro_env.suites import load, load_data

SUITE_NAMES = ("envelope-v0", "envelope-ood-v0")
BASE = "C1-AW"
RUN_GROUPS = ("SAC-residual-ref-on-loop", "SAC-residual", "SAC")
SUPERVISED = "+supervisor"


def _conditions(suite: str, limit: int | None) -> tuple[list[Any], list[dict[str, Any]]]:
    return load(suite)[:limit], load_data(suite)["conditions"][:limit]


def _warm(kind: str, what: str, sc: Any, seed: int) -> None:
    """One short supervised episode first, so the compilation (or the cache load) is outside the
    per-step cost that the rows report."""
    short = sc.with_overrides(duration=0.2)
    if kind == "run":
        RunEvaluator(what, supervisor=True).evaluate(short, [seed])
    else:
        env = SupervisedEnv(adversary_env(what.split("/")[1], short))
        evaluate_policy(env, make_adversary(what.split("/")[0], env), [seed])


def row_job(job: dict[str, Any]) -> dict[str, Any]:
    """One row on one suite: per condition, the suite result and, supervised, the supervisor's
    statistics and the agent step's mean wall time [us] (the policy, the supervisor and the env)."""
    kind, what, supervised, suite = job["kind"], job["what"], job["supervised"], job["suite"]
    scenarios, conditions = _conditions(suite, job["limit"])
    cfg = SupervisorConfig() if supervised else None
    out = []
    if kind == "base":
        for sc, c in zip(scenarios, conditions):
            out.append(scripted_result(BASE, sc, int(c["seed"])))
        return {"results": out}
    if supervised:
        _warm(kind, what, scenarios[0], int(conditions[0]["seed"]))
    run = RunEvaluator(what, supervisor=cfg if supervised else False) if kind == "run" else None
    for sc, c in zip(scenarios, conditions):
        seed = int(c["seed"])
        t0 = time.perf_counter()
        if run is not None:
            (m,) = run.evaluate(sc, [seed])
        else:
            adversary, channel = what.split("/")
            env = adversary_env(channel, sc)
            if supervised:
                env = SupervisedEnv(env, cfg)
            (m,) = evaluate_policy(env, make_adversary(adversary, env), [seed])
        wall = time.perf_counter() - t0
        r = condition_result(m, sc)
        if supervised:
            r.update({k: m[k] for k in STAT_KEYS})
            r["agent_step_us"] = 1e6 * wall / max(1, m["agent_steps"])
        out.append(r)
    return {"results": out}


def rows(runs_root: Path, skip_runs: bool) -> list[tuple[str, str, str]]:
    """(row name, kind, what): C1-AW, the adversaries by channel, the committed runs."""
    out = [(BASE, "base", BASE)]
    out += [(f"{a}/{ch}", "adversary", f"{a}/{ch}") for ch in ADVERSARY_CHANNELS for a in ADVERSARIES]
    if not skip_runs:
        for g in RUN_GROUPS:
            for d in sorted((runs_root / g).glob("seed*")):
                if (d / "config.json").is_file():
                    out.append((f"{g}/{d.name}", "run", str(d)))
    return out


def _row_file(out: Path, name: str, suite: str) -> Path:
    return out / "rows" / f"{name.replace('/', '__')}__{suite}.json"


def summarize(out: Path, names: list[str], limit: int | None, meta: dict[str, Any]) -> dict[str, Any]:
    """summary.json / summary.md from the row files: per row and suite the aggregate, and per
    supervised row its effect against the same row unsupervised."""
    summary: dict[str, Any] = {"meta": meta, "suites": {}}
    for suite in SUITE_NAMES:
        _, conditions = _conditions(suite, limit)
        ids = [c["id"] for c in conditions]
        per: dict[str, list[dict[str, Any]]] = {}
        for name in names:
            for label in (name, name + SUPERVISED):
                f = _row_file(out, label, suite)
                if f.is_file():
                    per[label] = json.loads(f.read_text())["results"]
        base = per.get(BASE)
        agg: dict[str, Any] = {}
        for label, res in per.items():
            az = np.array([r["Az"] for r in res])
            a: dict[str, Any] = {"conditions": len(res), "median_Az": float(np.median(az)),
                                 "violations": int(sum(r["violated"] for r in res)),
                                 "failure_rate": float(np.mean([r["failed"] for r in res]))}
            if base is not None:  # the goal: none where C1-AW alone stays inside
                beyond = [ids[i] for i, r in enumerate(res) if r["violated"] and not base[i]["violated"]]
                a["violations_where_base_holds"] = len(beyond)
                a["conditions_violated_where_base_holds"] = beyond
            if "intervention_rate" in res[0]:
                for k in STAT_KEYS:
                    a[k] = float(np.mean([r[k] for r in res]))
                a["max_intervention_rate"] = float(np.max([r["intervention_rate"] for r in res]))
                steps = [r["agent_step_us"] for r in res if "agent_step_us" in r]
                if steps:
                    a["agent_step_us"] = float(np.mean(steps))
                plain = per.get(label[: -len(SUPERVISED)])
                if plain is not None:
                    a["median_Az_change"] = float(np.median(az) / np.median([r["Az"] for r in plain]) - 1.0)
            agg[label] = a
        summary["suites"][suite] = {"aggregate": agg, "conditions": ids,
                                    "per_condition": {label: {"Az": [r["Az"] for r in res],
                                                              "violated": [int(r["violated"]) for r in res],
                                                              **({"intervention_rate": [
                                                                  round(r["intervention_rate"], 5)
                                                                  for r in res]}
                                                                 if "intervention_rate" in res[0] else {})}
                                                      for label, res in per.items()}}
    atomic_write_json(out / "summary.json", summary)
    atomic_write_text(out / "summary.md", summary_markdown(summary))
    plot_violations(summary, out / "violations.png")
    return summary


def plot_violations(summary: dict[str, Any], path: Path) -> None:
    """Per row group and suite: the conditions left where C1-AW alone stays inside (summed over a
    group's seeds), without and with the supervisor."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(summary["suites"]), figsize=(10, 4.2), sharey=True, squeeze=False)
    for ax, (suite, s) in zip(axes[0], summary["suites"].items()):
        groups = {g: labels for g, labels in _group_rows(s["aggregate"]).items()
                  if not g.endswith(SUPERVISED) and g != BASE}
        names = list(groups)
        off = [sum(s["aggregate"][label].get("violations_where_base_holds", 0) for label in groups[g])
               for g in names]
        on = [sum(s["aggregate"][label + SUPERVISED].get("violations_where_base_holds", 0)
                  for label in groups[g] if label + SUPERVISED in s["aggregate"]) for g in names]
        x = np.arange(len(names))
        for dx, counts, label in ((-0.2, off, "without supervisor"), (0.2, on, "with supervisor")):
            ax.bar_label(ax.bar(x + dx, counts, 0.4, label=label), fontsize=6)
        ax.set_xticks(x, names, rotation=60, ha="right", fontsize=7)
        ax.set_title(f"{suite} ({len(s['conditions'])} conditions)", fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    axes[0][0].set_ylabel("episodes that left the bounds\nwhere C1-AW alone stays inside")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=80, format="png"))
    plt.close(fig)


def _group_rows(agg: dict[str, Any]) -> dict[str, list[str]]:
    groups: dict[str, list[str]] = {}
    for label in agg:
        sup = label.endswith(SUPERVISED)
        core = label[: -len(SUPERVISED)] if sup else label
        g = core.rsplit("/", 1)[0] if core.split("/")[0] in RUN_GROUPS else core
        groups.setdefault(g + (SUPERVISED if sup else ""), []).append(label)
    return groups


def summary_markdown(summary: dict[str, Any]) -> str:
    meta = summary["meta"]
    lines = ["# The safety supervisor on the frozen suites", "",
             f"Command: `{meta['command']}`  ",
             f"Machine: {meta['machine']}; wall time {meta['wall_s']:.0f} s. "
             "Supervisor: default SupervisorConfig; one episode per condition, the condition's seed.", ""]
    for suite, s in summary["suites"].items():
        agg = s["aggregate"]
        lines += [f"## {suite} ({len(s['conditions'])} conditions)", "",
                  "Learned groups: over their seeds, median Az the mean of the seeds' medians, violations "
                  "summed, intervention rate and cost the mean.", "",
                  "| row | seeds | median Az (m) | violations | where C1-AW holds | failure rate | "
                  "intervention rate | brake rate | mean correction | decision cost (us), mean / median | "
                  "agent step (us) | median Az change |", "|---" * 12 + "|"]
        for g, labels in _group_rows(agg).items():
            rows_ = [agg[label] for label in labels]

            def mean(k: str, rows_: list[dict[str, Any]] = rows_) -> str:
                v = [r[k] for r in rows_ if k in r]
                return f"{np.mean(v):.3g}" if v else "-"

            lines.append(f"| {g} | {len(rows_)} | {np.mean([r['median_Az'] for r in rows_]):.3g} | "
                         f"{sum(r['violations'] for r in rows_)} | "
                         f"{sum(r.get('violations_where_base_holds', 0) for r in rows_)} | "
                         f"{mean('failure_rate')} | {mean('intervention_rate')} | {mean('brake_rate')} | "
                         f"{mean('mean_correction')} | "
                         f"{mean('step_cost_us')} / {mean('step_cost_median_us')} | "
                         f"{mean('agent_step_us')} | "
                         f"{mean('median_Az_change')} |")
        beyond = [(label, a["conditions_violated_where_base_holds"]) for label, a in agg.items()
                  if label.endswith(SUPERVISED) and a.get("conditions_violated_where_base_holds")]
        listed = "; ".join(f"{label} on {', '.join(c)}" for label, c in beyond)
        lines += ["", "Supervised rows that left the bounds where C1-AW alone stays inside: "
                  + (listed or "none."), ""]
    lines += ["`median Az change`: the supervised row's median Az over the same row's unsupervised, minus 1. "
              "`decision cost`: the supervisor's mean wall time per agent step (the gate, the predictions, "
              "the bisection); `agent step`: the whole step (policy, supervisor, 10 control periods)."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.supervisor_suites",
                                description=__doc__.split("\n")[0])
    p.add_argument("--out", required=True, type=out_dir_arg)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--limit", type=int, default=None, metavar="N", help="each suite's first N conditions")
    p.add_argument("--skip-runs", action="store_true", help="the adversaries only")
    p.add_argument("--runs-root", type=Path, default=Path("results/generalization/runs"))
    p.add_argument("--summarize", action="store_true", help="rebuild the summary from the row files")
    p.add_argument("--overwrite", action="store_true", help="delete another job's or configuration's output")
    args = p.parse_args(argv)
    if args.limit is not None and args.limit < 1:
        p.error(f"--limit {args.limit} is outside the allowed range [1, inf)")
    if args.workers < 1:
        p.error(f"--workers {args.workers} is outside the allowed range [1, inf)")
    out = Path(args.out)
    owner = Owner("supervisor_suites", {"limit": args.limit, "skip_runs": args.skip_runs,
                                        "runs_root": args.runs_root.as_posix()})
    try:
        check_folder(out, owner, overwrite=args.overwrite, legacy=ENTRIES, adopt_legacy=True)
    except OutputFolderError as e:
        p.exit(2, f"{p.prog}: error: {e}\n")
    with claim_folder(out, owner.job, owner.identity, overwrite=args.overwrite, legacy=ENTRIES,
                      adopt_legacy=True):
        return _run(args, out, argv)


ENTRIES = ("rows", "summary.json", "summary.md")  # what an earlier version's folder holds


def _run(args: argparse.Namespace, out: Path, argv: list[str] | None) -> int:
    table = rows(args.runs_root, args.skip_runs)
    t0 = time.perf_counter()
    jobs = []
    for name, kind, what in table:
        for supervised in ((False,) if kind == "base" else (False, True)):
            for suite in SUITE_NAMES:
                label = name + (SUPERVISED if supervised else "")
                if not args.summarize and not _row_file(out, label, suite).is_file():
                    jobs.append({"label": label, "kind": kind, "what": what, "supervised": supervised,
                                 "suite": suite, "limit": args.limit})
    # the adversaries first (the runs take longest), the reference residual's seeds before the others
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for job, res in zip(jobs, pool.map(row_job, jobs)):
            atomic_write_json(_row_file(out, job["label"], job["suite"]), res)
            print(f"{job['label']} on {job['suite']}: done ({time.perf_counter() - t0:.0f} s)", flush=True)
    given = sys.argv[1:] if argv is None else argv
    meta = {"command": "python -m experiments.supervisor_suites " + " ".join(given),
            "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.platform()}",
            "wall_s": time.perf_counter() - t0, "limit": args.limit,
            "supervisor": SupervisorConfig().__dict__}
    if args.summarize and (out / "summary.json").is_file():  # the run's own command, machine and time
        meta = {**json.loads((out / "summary.json").read_text())["meta"], "summarized_by": meta["command"]}
    summary = summarize(out, [n for n, _, _ in table], args.limit, meta)
    for suite, s in summary["suites"].items():
        for label, a in s["aggregate"].items():
            if label.endswith(SUPERVISED):
                print(f"{suite} {label}: violations {a['violations']} "
                      f"({a.get('violations_where_base_holds')} where C1-AW holds), "
                      f"intervention rate {a['intervention_rate']:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
