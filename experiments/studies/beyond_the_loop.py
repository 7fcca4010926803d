"""The leaderboard's rows against the scripted integral loop, on the figures of issue 33.

    python -m experiments.studies.beyond_the_loop [--board results/leaderboard/leaderboard.json]
        [--rows NAME,NAME] [--out FILE.json]

For each row of a leaderboard (by default every learned row; a scripted row such as MPC enters as
one seed), from its seeds' per-condition Az as the board stores them, and each suite, against the
row ``C1-AW + integral loop`` and against ``C1-AW`` on the same conditions and seeds:

- the median Az, as the generalisation benchmark's summaries give it (the mean over training seeds of
  each seed's median over the conditions) and as the board pools it (seeds x conditions), each over
  the loop's median;
- the win rate against the loop (the share of seed x condition pairs with a lower Az);
- IQM and CVaR10 of Az (pooled, as the board computes them) over the loop's;
- the bounds left: pairs where the row left the bounds and C1-AW did not;
- the worst ratio to C1-AW over all pairs (and its condition and seed), and the number of pairs
  more than 10 % above it; the same count for the loop itself, per condition.

Prints a Markdown table per suite and, with ``--out``, writes the figures as JSON. Reads only the
board; the board's own command makes the scores (``python -m experiments.leaderboard``).

    python -m experiments.studies.beyond_the_loop --benchmark results/B [...] --rows NAME,...

adds each learned group of a generalisation benchmark that is not on the board as a row, from its
runs' ``job_result.json`` (each seed's Az and bounds on each condition: the episodes the board would
play, since the board's scores of a group it holds equal its benchmark's, tested): the way to judge a
group whose models are no longer there. Its supervised row cannot be made this way.

    python -m experiments.studies.beyond_the_loop --validation results/B/runs/GROUP [...] [--loop-from RUN]
        [--out FILE]

reads instead, for each run of each group on the loop, the held-out validation draws that chose its
checkpoint (``selection.json``: the chosen model's Az and the loop's, a = 0, on the same draws) and
splits them by the family each draw came from (the nominal ``example3-random``, the mismatched
``mismatch-random``): per seed, the geometric mean of the agent's Az over the loop's on each, the
win rate, and what an ideal gate would give (the nominal draws played by the loop, the others by
the agent): the bound of any gate that only switches the residual off on the nominal plant; and
each run's validation curve, every candidate checkpoint's geometric mean over the loop's. Runs
without a ``selection.json`` yet (training, or stopped before their selection) are listed as
pending and left out of the figures. A group on another base (the MPC) needs ``--loop-from RUN``, a
run on the loop validated on the same draws, whose zero action gives the loop's Az there; its
figures then add the agent against its own base (``geo_vs_base``, ``win_rate_vs_base``) and the
base against the loop (``base_geo_vs_loop``).

The study of ``docs/beyond-the-loop.md``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from agents import statistics as st
from agents.cli_args import check_in_file, out_file_arg
from hydro_env.atomic import atomic_write_json

LOOP = "C1-AW + integral loop"
BASE = "C1-AW"
WORSE_BY = 0.10  # issue 33: no condition worse than C1-AW alone by more than this


def _scores(row: dict[str, Any], suite: str) -> tuple[np.ndarray, np.ndarray]:
    """(Az, violated) of a row on a suite as arrays of seeds x conditions."""
    s = row["scores"][suite]
    return np.asarray(s["Az"], dtype=float), np.asarray(s["violated"], dtype=bool)


def benchmark_rows(bench: Path, board: dict[str, Any]) -> list[dict[str, Any]]:
    """The learned groups of a generalisation benchmark as board rows (``scores`` only), on the
    board's conditions in the board's order: each run's episodes from its ``job_result.json``, in the
    order of the conditions of the benchmark's ``summary.json``."""
    summary = json.loads(check_in_file(bench / "summary.json", option="--benchmark").read_text())
    rows = []
    for group, runs in summary["runs"].items():
        results = [json.loads((bench / r / "job_result.json").read_text())["suites"] for r in runs]
        scores = {}
        for suite in board["suites"]:
            ids = [c["id"] for c in summary["suites"][suite]["conditions"]]
            if sorted(ids) != sorted(board["conditions"][suite]) or any(
                    len(res[suite]) != len(ids) for res in results):
                raise ValueError(f"{bench}: its {suite} conditions are not the board's")
            where = {c: k for k, c in enumerate(ids)}
            order = [where[c] for c in board["conditions"][suite]]
            scores[suite] = {"ids": list(board["conditions"][suite]),
                             "Az": [[float(res[suite][k]["Az"]) for k in order] for res in results],
                             "violated": [[bool(res[suite][k]["violated"]) for k in order]
                                          for res in results]}
        rows.append({"name": group, "kind": "learned", "spec": str(bench), "from_benchmark": True,
                     "scores": scores})
    return rows


def against_the_loop(board: dict[str, Any], name: str, suite: str) -> dict[str, Any]:
    """The figures of the module docstring for one row on one suite."""
    rows = {r["name"]: r for r in board["rows"]}
    for need in (name, LOOP, BASE):
        if need not in rows:
            raise ValueError(f"row {need!r} is not on the board (it has {sorted(rows)})")
    az, viol = _scores(rows[name], suite)
    loop, _ = _scores(rows[LOOP], suite)
    base, base_viol = _scores(rows[BASE], suite)
    if rows[name]["scores"][suite]["ids"] != rows[LOOP]["scores"][suite]["ids"]:
        raise ValueError(f"{name!r} and {LOOP!r} hold different conditions of {suite}")
    loop_median = float(np.median(loop))
    iqm, cvar = st.iqm, st.cvar
    ratio_base = az / base
    seed, cond = np.unravel_index(int(np.argmax(ratio_base)), ratio_base.shape)
    return {
        "row": name, "suite": suite, "seeds": int(az.shape[0]), "conditions": int(az.shape[1]),
        # where the scores came from: the board, or (--benchmark) the runs of the benchmark named
        "source": rows[name]["spec"] if rows[name].get("from_benchmark") else "board",
        "median_vs_loop_seed_mean": float(np.mean(np.median(az, axis=1)) / loop_median - 1),
        "median_vs_loop_seed_range": [float(np.min(np.median(az, axis=1)) / loop_median - 1),
                                      float(np.max(np.median(az, axis=1)) / loop_median - 1)],
        "median_vs_loop_pooled": float(np.median(az) / loop_median - 1),
        "win_rate_vs_loop": float(np.mean(az < loop)),
        "win_rate_vs_loop_seed_range": [float(np.min(np.mean(az < loop, axis=1))),
                                        float(np.max(np.mean(az < loop, axis=1)))],
        "iqm_vs_loop": float(iqm(az.ravel()) / iqm(loop.ravel()) - 1),
        "cvar10_vs_loop": float(cvar(az.ravel()) / cvar(loop.ravel()) - 1),
        "bounds_left_where_base_inside": int(np.sum(viol & ~base_viol)),
        "worst_ratio_to_base": float(np.max(ratio_base)),
        "worst_pair": {"condition": rows[name]["scores"][suite]["ids"][int(cond)], "seed_index": int(seed),
                       "Az": float(az[seed, cond]), "base_Az": float(base[0, cond]),
                       "loop_Az": float(loop[0, cond])},
        "pairs_worse_than_base_by_10pct": int(np.sum(ratio_base > 1.0 + WORSE_BY)),
        "loop_conditions_worse_than_base_by_10pct": int(np.sum(loop / base > 1.0 + WORSE_BY)),
        "pairs": int(az.size),
    }


def markdown(results: list[dict[str, Any]], suite: str) -> str:
    lines = [f"| `{suite}` | median vs loop (seed mean [range]) | pooled median vs loop | win rate vs loop "
             "[seed range] | IQM vs loop | CVaR10 vs loop | bounds left (C1-AW inside) | worst ratio to "
             "C1-AW | pairs > 1.1 x C1-AW |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        if r["suite"] != suite:
            continue
        lo, hi = r["median_vs_loop_seed_range"]
        wlo, whi = r["win_rate_vs_loop_seed_range"]
        lines.append(
            f"| {r['row']} | {100 * r['median_vs_loop_seed_mean']:+.1f} % "
            f"[{100 * lo:+.1f}, {100 * hi:+.1f}] | {100 * r['median_vs_loop_pooled']:+.1f} % | "
            f"{r['win_rate_vs_loop']:.2f} [{wlo:.2f}, {whi:.2f}] | "
            f"{100 * r['iqm_vs_loop']:+.1f} % | {100 * r['cvar10_vs_loop']:+.1f} % | "
            f"{r['bounds_left_where_base_inside']} of {r['pairs']} | {r['worst_ratio_to_base']:.2f} | "
            f"{r['pairs_worse_than_base_by_10pct']} of {r['pairs']} |")
    return "\n".join(lines)


def _geo_ratio(az: list[float], loop: np.ndarray) -> float:
    """The geometric mean of az / loop over the draws, minus 1."""
    return float(np.exp(np.log(np.asarray(az, dtype=float) / loop).mean()) - 1)


def validation_split(group_dir: Path, loop_run: Path | None = None) -> dict[str, Any]:
    """The validation figures of the module docstring for one group folder. A group on another base
    (the MPC) is compared with the loop on the same draws through ``loop_run``, a run on the loop whose
    ``selection.json`` holds the loop's Az there (its zero action), and with its own base (its zero
    action: ``geo_vs_base``)."""
    from agents.selection import CheckpointSelection, validation_scenarios
    from agents.training import RunConfig, read_selection

    runs = (sorted(p for p in group_dir.iterdir() if (p / "config.json").is_file())
            if group_dir.is_dir() else [])
    if not runs:
        raise ValueError(f"{str(group_dir)!r} holds no run folder: give a learned group's folder, such as "
                         "results/generalization/runs/SAC-residual-ref-on-loop")
    per_seed, pending, nominal = [], [], None
    for run in runs:
        rec = read_selection(run)
        config = RunConfig.read(run / "config.json")
        on_loop = config.hyperparameters.integral_prior_gain > 0.0
        if not on_loop and loop_run is None:
            raise ValueError(f"run {str(run)!r} is not on the integral loop: give --loop-from, a run on the "
                             "loop whose validation draws are the same")
        if rec is None:  # still training, or stopped before its selection: counted, not scored
            pending.append(run.name)
            continue
        if nominal is None:
            rule = CheckpointSelection(draws=len(rec["seeds"]), seed0=rec["seeds"][0])
            nominal = np.array(["example3" in sc.name for sc in validation_scenarios(rec["family"], rule)])
        base = np.asarray(rec["zero_action"]["Az"], dtype=float)
        loop = base if on_loop else _loop_on_draws(loop_run, rec)
        agent = np.asarray(rec["candidates"][str(rec["chosen_step"])]["Az"], dtype=float)
        log_r = np.log(agent / loop)
        gated = np.where(nominal, 0.0, log_r)
        own = {} if on_loop else {"geo_vs_base": float(np.exp(np.log(agent / base).mean()) - 1),
                                  "base_geo_vs_loop": float(np.exp(np.log(base / loop).mean()) - 1),
                                  "win_rate_vs_base": float(np.mean(agent < base))}
        per_seed.append({"seed": config.seed, "chosen_step": rec["chosen_step"], **own,
                         "geo_vs_loop": float(np.exp(log_r.mean()) - 1),
                         "geo_vs_loop_nominal": float(np.exp(log_r[nominal].mean()) - 1),
                         "geo_vs_loop_mismatch": float(np.exp(log_r[~nominal].mean()) - 1),
                         "win_rate_vs_loop": float(np.mean(agent < loop)),
                         "ideal_gate_geo_vs_loop": float(np.exp(gated.mean()) - 1),
                         "ideal_gate_win_rate_bound": float(np.mean(~nominal & (agent < loop))),
                         # every candidate's geometric mean over the loop's: the run's validation curve
                         "curve": {k: _geo_ratio(c["Az"], loop) for k, c in
                                   sorted(rec["candidates"].items(), key=lambda kc: int(kc[0]))}})
    if not per_seed:
        raise ValueError(f"{str(group_dir)!r}: no run has chosen its checkpoint yet (no selection.json)")
    keys = [k for k in per_seed[0] if k not in ("seed", "chosen_step", "curve")]
    return {"group": str(group_dir), "draws": int(len(nominal)), "nominal_draws": int(nominal.sum()),
            "per_seed": per_seed, "pending": pending,
            "mean": {k: float(np.mean([r[k] for r in per_seed])) for k in keys}}


def _loop_on_draws(loop_run: Path, rec: dict[str, Any]) -> np.ndarray:
    """The loop's Az on a selection record's draws: the zero action of ``loop_run``'s own record,
    refused unless it is a run on the loop with the same family and draws."""
    from agents.training import RunConfig, read_selection

    other = read_selection(loop_run)
    if other is None or RunConfig.read(loop_run / "config.json").hyperparameters.integral_prior_gain == 0.0:
        raise ValueError(f"--loop-from {str(loop_run)!r} must be a run on the integral loop that has chosen "
                         "its checkpoint (selection.json)")
    if other["seeds"] != rec["seeds"] or other["family"] != rec["family"]:
        raise ValueError(f"--loop-from {str(loop_run)!r} was validated on other draws than the group's")
    return np.asarray(other["zero_action"]["Az"], dtype=float)


def validation_markdown(results: list[dict[str, Any]]) -> str:
    lines = ["| group (seeds) | vs loop, geo mean | on the nominal draws | on the mismatched draws | "
             "win rate | ideal gate, geo mean | ideal gate, win rate at most |",
             "|---|---|---|---|---|---|---|"]
    for r in results:
        m = r["mean"]
        n = f"{len(r['per_seed'])}" + (f", {len(r['pending'])} pending" if r.get("pending") else "")
        lines.append(f"| {Path(r['group']).name} ({n}) | {100 * m['geo_vs_loop']:+.1f} % | "
                     f"{100 * m['geo_vs_loop_nominal']:+.1f} % | {100 * m['geo_vs_loop_mismatch']:+.1f} % | "
                     f"{m['win_rate_vs_loop']:.2f} | {100 * m['ideal_gate_geo_vs_loop']:+.1f} % | "
                     f"{m['ideal_gate_win_rate_bound']:.2f} |")
    on_bases = [r for r in results if "geo_vs_base" in r["mean"]]
    if on_bases:  # the groups on another base, against it
        lines += ["", "| group | vs its base, geo mean | win rate vs its base | its base vs the loop, "
                  "geo mean |", "|---|---|---|---|"]
        lines += [f"| {Path(r['group']).name} | {100 * r['mean']['geo_vs_base']:+.1f} % | "
                  f"{r['mean']['win_rate_vs_base']:.2f} | {100 * r['mean']['base_geo_vs_loop']:+.1f} % |"
                  for r in on_bases]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--board", default="results/leaderboard/leaderboard.json", help="a leaderboard.json")
    ap.add_argument("--rows", default=None, help="rows, comma-separated (default: every learned row)")
    ap.add_argument("--benchmark", nargs="+", type=Path, default=[],
                    help="generalisation benchmarks whose learned groups enter as rows (not on the board)")
    ap.add_argument("--validation", nargs="+", type=Path, default=None,
                    help="learned groups' folders: their validation draws instead of the board")
    ap.add_argument("--loop-from", type=Path, default=None,
                    help="with --validation: a run on the loop, the loop's Az on the same draws for a "
                         "group on another base (the MPC)")
    # checked at parse time, before any work (agents.cli_args): a folder, or a path under a file, is refused
    ap.add_argument("--out", type=out_file_arg, default=None, help="the JSON file to write")
    a = ap.parse_args(argv)
    if a.validation is not None:
        try:
            results = [validation_split(g, a.loop_from) for g in a.validation]
        except (OSError, KeyError, ValueError, json.JSONDecodeError) as e:
            ap.error(str(e).splitlines()[0])
        print(validation_markdown(results))
        if a.out is not None:
            atomic_write_json(a.out, results)
        return results
    try:
        board = json.loads(check_in_file(a.board, option="--board").read_text())
        on_board = {r["name"] for r in board["rows"]}
        for bench in a.benchmark:
            board["rows"] += [r for r in benchmark_rows(bench, board) if r["name"] not in on_board]
        names = (a.rows.split(",") if a.rows else
                 [r["name"] for r in board["rows"] if r["kind"] == "learned"])
        results = [against_the_loop(board, n, s) for s in board["suites"] for n in names]
    except (OSError, KeyError, ValueError, json.JSONDecodeError) as e:
        ap.error(str(e).splitlines()[0])
    for s in board["suites"]:
        print(markdown(results, s), end="\n\n")
    if a.out is not None:
        atomic_write_json(a.out, results)
    return results


if __name__ == "__main__":
    main()
