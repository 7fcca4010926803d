"""A learned group of a generalisation benchmark against the scripted integral loop, condition by
condition on the same suite (the same conditions and seeds in both summaries).

    python -m experiments.studies.compare_conditions --learned results/generalization-integral-prior \
        --group SAC-residual-ref-on-loop [--loop results/integral-loop] [--suite envelope-v0]

For each training seed: the median Az of the group over the loop's, the share of conditions where
the group's Az is below the loop's, the worst ratio; then the mean and range over seeds. Prints
them, and with ``--out FILE`` writes them as JSON.

A finished study; its story is told in ``docs/generalization.md``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from agents.cli_args import out_file_arg
from hydro_env.atomic import atomic_write_json

LOOP = "C1-AW + integral loop"


def compare(learned_dir: Path, group: str, loop_dir: Path, suite: str) -> dict[str, Any]:
    g = json.loads((learned_dir / "summary.json").read_text())["suites"][suite]["conditions"]
    lp = {r["condition"]: r["Az"][LOOP] for r in json.loads((loop_dir / "summary.json").read_text())[
        "suites"][suite]["conditions"]}
    missing = [r["id"] for r in g if r["id"] not in lp]
    if missing or len(lp) != len(g):
        raise ValueError(f"the two summaries hold different conditions of {suite} (first missing: "
                         f"{missing[:1] or sorted(set(lp) - {r['id'] for r in g})[:1]})")
    if group not in g[0]["Az"]:
        raise ValueError(f"group = {group!r} is not in {learned_dir}/summary.json "
                         f"(it has {sorted(g[0]['Az'])})")
    az = np.array([r["Az"][group] for r in g], dtype=float)          # conditions x seeds
    ref = np.array([lp[r["id"]] for r in g], dtype=float)[:, None]
    per_seed = {"median_vs_loop": (np.median(az, axis=0) / np.median(ref) - 1).tolist(),
                "win_rate_vs_loop": (az < ref).mean(axis=0).tolist(),
                "worst_ratio_to_loop": (az / ref).max(axis=0).tolist()}
    return {"suite": suite, "group": group, "conditions": len(g), "seeds": az.shape[1], "per_seed": per_seed,
            "mean": {k: float(np.mean(v)) for k, v in per_seed.items()},
            "range": {k: [float(min(v)), float(max(v))] for k, v in per_seed.items()}}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--learned", required=True, type=Path, help="a generalisation benchmark's folder")
    ap.add_argument("--group", required=True, help="its learned group")
    ap.add_argument("--loop", type=Path, default=Path("results/integral-loop"))
    ap.add_argument("--suite", default="envelope-v0")
    # checked at parse time, before any work (agents.cli_args): a folder, or a path under a file, is refused
    ap.add_argument("--out", type=out_file_arg, default=None, help="the JSON file to write")
    a = ap.parse_args(argv)
    try:
        r = compare(a.learned, a.group, a.loop, a.suite)
    except (FileNotFoundError, KeyError, ValueError) as e:
        ap.error(str(e))
    m, rg = r["mean"], r["range"]
    print(f"{r['group']} against the loop on {r['suite']} ({r['conditions']} conditions, "
          f"{r['seeds']} seeds): "
          f"median {100 * m['median_vs_loop']:+.1f} % [{100 * rg['median_vs_loop'][0]:+.1f}, "
          f"{100 * rg['median_vs_loop'][1]:+.1f}], win rate {m['win_rate_vs_loop']:.3f} "
          f"[{rg['win_rate_vs_loop'][0]:.3f}, {rg['win_rate_vs_loop'][1]:.3f}], worst ratio "
          f"{rg['worst_ratio_to_loop'][1]:.2f}")
    if a.out is not None:
        atomic_write_json(a.out, r)
    return r


if __name__ == "__main__":
    main()
