"""The bench's command line: every figure in one run, written as one JSON file (atomically)."""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from agents.cli_args import OutPathError, check_out_file
from experiments.bench.common import FULL, TARGETS, TINY, Budget, load_average, machine


def sections() -> tuple[tuple[str, Callable[[Budget], dict[str, Any]]], ...]:
    """The figure families in the order they run (imported here, so that a bad --out is refused
    before gymnasium, numba and torch load)."""
    from experiments.bench.distributed import bench_distributed
    from experiments.bench.first_use import bench_import
    from experiments.bench.reproduce import bench_reproduce
    from experiments.bench.sac_training import bench_sac
    from experiments.bench.sbx import bench_sbx
    from experiments.bench.solve_ivp import bench_solve_ivp
    from experiments.bench.step import bench_step
    from experiments.bench.suite import bench_suite
    from experiments.bench.throughput import bench_period, bench_substeps

    return (("step", bench_step), ("substeps", bench_substeps), ("period", bench_period),
            ("solve_ivp", bench_solve_ivp), ("sac", bench_sac), ("import", bench_import),
            ("reproduce_paper", bench_reproduce), ("distributed", bench_distributed),
            ("suite", bench_suite), ("sbx", bench_sbx))


def _verdict(name: str, value: float | None) -> str:
    op, target = TARGETS[name]
    if value is None:
        return f"{name:18s} = n/a          (target {op} {target:g})"
    ok = value <= target if op == "<=" else value >= target
    return f"{name:18s} = {value:<12.4g} (target {op} {target:g}: {'met' if ok else 'NOT met'})"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(prog="python -m experiments.bench",
                                 description="HydroServo's performance figures, one JSON file.")
    ap.add_argument("--out", required=True, type=Path, help="JSON file to write")
    ap.add_argument("--skip-reproduce", action="store_true",
                    help="do not time experiments.reproduce_paper (recorded as null)")
    ap.add_argument("--only", nargs="+", metavar="SECTION", default=None,
                    help="run only these figure families (of: step substeps period solve_ivp sac import "
                         "reproduce_paper distributed suite sbx); the file then holds only their figures")
    ap.add_argument("--tiny", action="store_true",
                    help="every figure on a tiny budget (a smoke run of a few seconds; numbers are noise)")
    args = ap.parse_args(argv)
    try:  # refuse a bad --out before a minute of measuring
        out = check_out_file(args.out, option="--out")
    except OutPathError as e:
        ap.error(str(e))
    budget = TINY if args.tiny else FULL
    t_start = time.perf_counter()
    result: dict[str, Any] = {"machine": machine(), "targets": {k: list(v) for k, v in TARGETS.items()},
                              "budget": "tiny" if args.tiny else "full"}
    todo = [s for s in sections() if not (args.skip_reproduce and s[0] == "reproduce_paper")]
    if args.only is not None:
        names = [s[0] for s in todo]
        unknown = sorted(set(args.only) - set(names))
        if unknown:
            ap.error(f"--only {unknown}: unknown section(s); accepted: {names}")
        todo = [s for s in todo if s[0] in args.only]
        result["only"] = list(args.only)
    if args.skip_reproduce:
        result["reproduce_paper_s"] = None
        result["reproduce_paper_note"] = "skipped (--skip-reproduce)"
    timings = {}
    for name, fn in todo:
        t0 = time.perf_counter()
        result.update(fn(budget))
        timings[name] = time.perf_counter() - t0
        print(f"[bench] {name} done in {timings[name]:.1f} s", flush=True)
    result["section_wall_s"] = timings
    result["bench_wall_s"] = time.perf_counter() - t_start
    result["machine"]["load_average_end"] = load_average()
    from hydro_env.atomic import atomic_write_json  # imports hydro_env: after the --out check

    atomic_write_json(out, result)
    for name in TARGETS:
        if args.only is None or name in result:
            print(_verdict(name, result.get(name)))
    if "vs_solve_ivp_tolerances_only" in result:
        print(f"  (vs_solve_ivp_tolerances_only = {result['vs_solve_ivp_tolerances_only']:.4g}: RK45 by "
              f"tolerances alone, less accurate than ours; vs_solve_ivp_substep_1ms = "
              f"{result['vs_solve_ivp_substep_1ms']:.4g})")
    print(f"wrote {out} in {result['bench_wall_s']:.1f} s")
    return result
