"""Two learning benchmarks of the same budget side by side, one per SAC backend: each agent's indices
with their 95 % intervals over training seeds, Welch's t-test on the seed means, and the wall times.

    python -m experiments.studies.compare_backends --a results/benchmark --b results/benchmark-sbx \
        [--out results/benchmark-sbx]

Writes ``OUT/backend_comparison.json`` and ``OUT/backend_comparison.md`` (default OUT: the --b
folder). The benchmark's ``ci95`` is the half-width of the t-interval over training seeds, so each
seed-to-seed standard deviation is recovered exactly from it: s = ci95 sqrt(n) / t(0.975, n-1).
The two benchmarks must share the budget (steps, seeds, evaluation seeds): otherwise the comparison
is refused, naming what differs.

A finished study; its story is told in ``docs/backends.md``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from agents.cli_args import check_out_dir
from agents.output_folder import Owner, check_folder, claim_folder, hold_folder

INDICES = ("Mz", "Az", "Sz")


def _read(folder: Path) -> dict[str, Any]:
    p = folder / "summary.json"
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileNotFoundError(f"{p} does not exist: not a finished benchmark folder") from None


def _algo(summary: dict[str, Any]) -> str:
    # per agent in today's summaries; older ones (a flat format-1 record) predate the backends: sb3
    hps = summary["meta"].get("hyperparameters", {})
    algos = {hp.get("algo", "sb3") for hp in hps.values() if isinstance(hp, dict)} or {"sb3"}
    return "/".join(sorted(algos))


def _std(entry: dict[str, Any], n: int) -> float | None:
    from scipy import stats

    if entry.get("ci95") is None or n < 2:
        return None
    return entry["ci95"] * math.sqrt(n) / float(stats.t.ppf(0.975, n - 1))


def welch(m1: float, s1: float, n1: int, m2: float, s2: float, n2: int) -> float:
    """Two-sided p-value of Welch's t-test from means, standard deviations and counts."""
    from scipy import stats

    v1, v2 = s1 * s1 / n1, s2 * s2 / n2
    if v1 + v2 == 0.0:
        return 1.0 if m1 == m2 else 0.0
    t = (m1 - m2) / math.sqrt(v1 + v2)
    dof = (v1 + v2) ** 2 / (v1 * v1 / (n1 - 1) + v2 * v2 / (n2 - 1))
    return float(2.0 * stats.t.sf(abs(t), dof))


def compare(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    if a["budget"] != b["budget"]:
        diff = {k: (a["budget"].get(k), b["budget"].get(k)) for k in set(a["budget"]) | set(b["budget"])
                if a["budget"].get(k) != b["budget"].get(k)}
        raise ValueError(f"the benchmarks have different budgets {diff}: compare equal budgets only")
    rows = []
    for scen, agents in a["scenarios"].items():
        for agent, ra in agents.items():
            rb = b["scenarios"].get(scen, {}).get(agent)
            if rb is None:
                continue
            row: dict[str, Any] = {"scenario": scen, "agent": agent, "seeds": ra["seeds"],
                                   "violations": [ra["violations"], rb["violations"]]}
            for key in INDICES:
                ea, eb = ra[key], rb[key]
                sa, sb = _std(ea, ra["seeds"]), _std(eb, rb["seeds"])
                cell: dict[str, Any] = {"a": ea, "b": eb, "ratio_b_over_a": eb["mean"] / ea["mean"]}
                if sa is not None and sb is not None:
                    cell["welch_p"] = welch(ea["mean"], sa, ra["seeds"], eb["mean"], sb, rb["seeds"])
                    lo_a, hi_a = ea["mean"] - ea["ci95"], ea["mean"] + ea["ci95"]
                    lo_b, hi_b = eb["mean"] - eb["ci95"], eb["mean"] + eb["ci95"]
                    cell["intervals_overlap"] = bool(lo_a <= hi_b and lo_b <= hi_a)
                row[key] = cell
            rows.append(row)
    return {"a": {"algo": _algo(a), "wall_time_s": a["meta"].get("wall_time_s"),
                  "train_s_total": sum(a["meta"].get("train_s", {}).values())},
            "b": {"algo": _algo(b), "wall_time_s": b["meta"].get("wall_time_s"),
                  "train_s_total": sum(b["meta"].get("train_s", {}).values())},
            "budget": a["budget"], "rows": rows}


def markdown(c: dict[str, Any], a_dir: str, b_dir: str) -> str:
    na, nb = c["a"]["algo"], c["b"]["algo"]
    lines = [f"# Learning benchmark: {na} ({a_dir}) against {nb} ({b_dir})", "",
             f"Budget: {c['budget']}. Means over training seeds, +- the 95 % t-interval; p: Welch's "
             "t-test on the seed means. The scripted rows (C1, PID) run the same episodes on both "
             "sides (their interval is over evaluation seeds): equal columns there show that the "
             "environment and the evaluation are the same.", "",
             f"| scenario | agent | Az {na} (m) | Az {nb} (m) | {nb}/{na} | p | intervals overlap | "
             "violations |", "|---|---|---|---|---|---|---|---|"]

    def fmt(e: dict[str, Any]) -> str:
        return f"{e['mean']:.3g}" + ("" if e.get("ci95") is None else f" +- {e['ci95']:.2g}")

    for r in c["rows"]:
        az = r["Az"]
        p = "" if "welch_p" not in az else f"{az['welch_p']:.2g}"
        ov = "" if "intervals_overlap" not in az else ("yes" if az["intervals_overlap"] else "**no**")
        va, vb = r["violations"]
        lines.append(f"| {r['scenario']} | {r['agent']} | {fmt(az['a'])} | {fmt(az['b'])} | "
                     f"{az['ratio_b_over_a']:.2f} | {p} | {ov} | {va} / {vb} |")
    wa, wb = c["a"]["wall_time_s"], c["b"]["wall_time_s"]
    ta, tb = c["a"]["train_s_total"], c["b"]["train_s_total"]
    lines += ["", f"Wall time of the whole benchmark: {wa:.0f} s ({na}) against {wb:.0f} s ({nb}), "
              f"{wa / wb:.2f} times; training time summed over runs: {ta:.0f} s against {tb:.0f} s, "
              f"{ta / tb:.2f} times. These are the two runs' own records: compare them only where both "
              "ran on the same machine at the same load (the speed ratio measured in one process is "
              "`sac_sbx_speedup` of `python -m experiments.bench`).", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--a", required=True, type=Path, help="the first benchmark folder (e.g. torch)")
    ap.add_argument("--b", required=True, type=Path, help="the second benchmark folder (e.g. sbx)")
    ap.add_argument("--out", type=Path, default=None, help="default: the --b folder")
    ap.add_argument("--overwrite", action="store_true", help="delete another job's output in --out first")
    args = ap.parse_args(argv)
    # the default --out is the --b benchmark's folder: the comparison joins its files under its lock;
    # another --out belongs to this comparison of these two folders
    annex = args.out is None or args.out.resolve() == args.b.resolve()
    owner = Owner("compare_backends", {"a": str(args.a.resolve()), "b": str(args.b.resolve())})
    legacy = ("backend_comparison.json", "backend_comparison.md")
    try:
        out = check_out_dir(args.out or args.b, option="--out", create=False)
        c = compare(_read(args.a), _read(args.b))
        if not annex:
            check_folder(out, owner, overwrite=args.overwrite, legacy=legacy)
        claim = (hold_folder(out, owner.job) if annex else
                 claim_folder(out, owner.job, owner.identity, overwrite=args.overwrite, legacy=legacy))
    except (FileNotFoundError, ValueError) as e:  # OutputFolderError is a ValueError
        ap.error(str(e))
    from hydro_env.atomic import atomic_write_json, atomic_write_text

    md = markdown(c, str(args.a), str(args.b))
    with claim:
        atomic_write_json(out / "backend_comparison.json", c)
        atomic_write_text(out / "backend_comparison.md", md)
    print(md)
    return c


if __name__ == "__main__":
    main()
