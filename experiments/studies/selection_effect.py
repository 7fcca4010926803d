"""What the checkpoint selection changed: the selected model against the last one of the same run.

    python -m experiments.studies.selection_effect --benchmark results/generalization \
        [--out results/generalization/selection_effect.json]

For every learned group of a generalisation benchmark that chose its checkpoints (``select`` in its
configuration; agents.selection): each run's final ``model.zip`` plays the suites' conditions again
(one episode each, seeded with the condition's seed, as the benchmark does), and is set beside the
selected model's committed figures. Per training seed: the chosen step, the validation draws'
geometric-mean Az of both models, and on each suite the median Az relative to the base's median and
the win rate against the base, for both. Then the mean over seeds and the per-seed difference, so
the same training seeds are compared with themselves.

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


def _figures(az: np.ndarray, base: np.ndarray) -> dict[str, float]:
    return {"median_vs_base": float(np.median(az) / np.median(base) - 1.0),
            "win_rate": float(np.mean(az < base))}


def group_effect(bench: Path, summary: dict[str, Any], group: str) -> dict[str, Any]:
    from agents.evaluation import RunEvaluator
    from agents.selection import FINAL_MODEL, read_selection
    from hydro_env.suites import load

    base = summary["base"]
    seeds: list[dict[str, Any]] = []
    for k, rel in enumerate(summary["runs"][group]):
        run_dir = bench / rel
        record = read_selection(run_dir)
        if record is None:
            raise ValueError(f"{run_dir} holds no selection.json: the group {group!r} did not choose")
        last_step = max(int(s) for s in record["candidates"])  # the final model's key
        chosen = record["candidates"][str(record["chosen_step"])]
        final = record["candidates"][str(last_step)]
        # the last model is replayed only where it was not the one chosen (its figures are committed)
        last = None if record["chosen_step"] == last_step else RunEvaluator(run_dir, FINAL_MODEL)
        val = {"selected": chosen["geo_mean_Az"], "last": final["geo_mean_Az"],
               "zero_action": record["zero_action"]["geo_mean_Az"]}
        row: dict[str, Any] = {"run": rel, "chosen_step": record["chosen_step"],
                               "validation_geo_mean_Az": val, "suites": {}}
        for suite, s in summary["suites"].items():
            conds = s["conditions"]
            scs = load(suite)[:len(conds)]
            sel = np.array([c["Az"][group][k] for c in conds])
            ref = np.array([c["Az"][base] for c in conds])
            if last is None:
                az_last = sel
            else:
                az_last = np.array([last.evaluate(sc, [int(c["seed"])])[0]["Az"]
                                    for sc, c in zip(scs, conds)])
            row["suites"][suite] = {"selected": _figures(sel, ref), "last": _figures(az_last, ref),
                                    "last_Az": az_last.tolist()}
        seeds.append(row)
    out: dict[str, Any] = {"group": group, "base": base, "per_seed": seeds, "suites": {}}
    for suite in summary["suites"]:
        agg: dict[str, Any] = {}
        for key in ("median_vs_base", "win_rate"):
            a = np.array([r["suites"][suite]["selected"][key] for r in seeds])
            b = np.array([r["suites"][suite]["last"][key] for r in seeds])
            agg[key] = {"selected": float(a.mean()), "last": float(b.mean()),
                        "selected_minus_last": (a - b).tolist()}
        out["suites"][suite] = agg
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--benchmark", required=True, type=Path, help="a generalisation benchmark's folder")
    ap.add_argument("--out", type=out_file_arg, default=None, help="also write the figures to this JSON file")
    a = ap.parse_args(argv)
    try:
        summary = json.loads((a.benchmark / "summary.json").read_text())
    except FileNotFoundError:
        ap.error(f"--benchmark = {str(a.benchmark)!r} holds no summary.json")
    groups = sorted(summary.get("selected_steps", {}))
    if not groups:
        ap.error(f"--benchmark = {str(a.benchmark)!r}: no learned group chose its checkpoints")
    res = {"benchmark": str(a.benchmark), "groups": {}}
    for g in groups:
        try:
            r = group_effect(a.benchmark, summary, g)
        except (FileNotFoundError, ValueError) as e:
            ap.error(str(e))
        res["groups"][g] = r
        steps = ", ".join(str(s["chosen_step"]) for s in r["per_seed"])
        print(f"{g} (chosen steps {steps}):")
        for suite, agg in r["suites"].items():
            m, w = agg["median_vs_base"], agg["win_rate"]
            diff = ", ".join(f"{100 * d:+.1f}" for d in m["selected_minus_last"])
            print(f"  {suite}: median vs {r['base']} selected {100 * m['selected']:+.1f} %, last "
                  f"{100 * m['last']:+.1f} % (per seed, points: {diff}); win rate selected "
                  f"{w['selected']:.3f}, last {w['last']:.3f}")
    if a.out is not None:
        atomic_write_json(a.out, res)
    return res


if __name__ == "__main__":
    main()
