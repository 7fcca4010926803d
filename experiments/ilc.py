"""Iterative learning control on a repeated trajectory: Az per iteration (agents/iterative_learning.py).

    python -m experiments.ilc --scenario mismatch --base C1 --iterations 10 --out DIR \
        [--seed0 S] [--kp KP] [--kd KD] [--q-cutoff-hz HZ] [--shift-s S] [--bound-margin M]

Writes DIR/ilc_<scenario>_<base>.json (atomically): the configuration, the seeds and the metrics of
every iteration (index 0: the base controller alone), and prints Az per iteration. Episode k's
noise seed is S + k (default S = 20_000, the evaluation seeds; the defaults of ILCConfig were tuned
on 30_000 + k). ILC needs the same trajectory repeated: it has no meaning for one-shot conditions.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

from agents.cli_args import OutPathError, check_out_dir, int_arg, seed_arg
from agents.iterative_learning import BASES, DEFAULT_SEED0, ILCConfig, run_ilc
from agents.output_folder import OutputFolderError, Owner, check_folder, claim_folder, read_owner
from hydro_env.atomic import atomic_write_json
from hydro_env.metrics import AZ
from hydro_env.scenarios import SCENARIOS

ILC_OWNER = Owner("ilc", {})  # a folder of ILC results, one file per scenario and base (each records
ILC_LEGACY = ("ilc_*.json",)  # its configuration): the files of other runs stay, even with --overwrite


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="mismatch", choices=sorted(SCENARIOS))
    ap.add_argument("--base", default="C1", choices=BASES)
    ap.add_argument("--iterations", type=int_arg(0), default=10)
    ap.add_argument("--seed0", type=seed_arg, default=DEFAULT_SEED0, help="episode k's seed is SEED0 + k")
    ap.add_argument("--out", required=True)
    ap.add_argument("--overwrite", action="store_true",
                    help="delete another job's output in --out first (other ILC results stay)")
    defaults = ILCConfig()
    for f in dataclasses.fields(ILCConfig):
        ap.add_argument(f"--{f.name.replace('_', '-')}", type=float, default=getattr(defaults, f.name))
    a = ap.parse_args(argv)
    try:
        out = check_out_dir(a.out, option="--out", create=False)  # made once the result is there
        config = ILCConfig(**{f.name: getattr(a, f.name) for f in dataclasses.fields(ILCConfig)})
        holder = read_owner(out) if out.is_dir() else None
        overwrite = a.overwrite and holder not in (None, ILC_OWNER)  # another job's output only
        check_folder(out, ILC_OWNER, overwrite=overwrite, legacy=ILC_LEGACY, adopt_legacy=True)
    except (OutPathError, OutputFolderError, ValueError) as e:
        ap.error(str(e))
    seeds = [a.seed0 + k for k in range(a.iterations + 1)]
    t0 = time.perf_counter()
    rows = run_ilc(a.scenario, a.base, a.iterations, seeds=seeds, config=config)
    wall = time.perf_counter() - t0
    result = {"scenario": a.scenario, "base": a.base, "iterations": a.iterations, "seeds": seeds,
              "config": dataclasses.asdict(config), "wall_s": wall, "metrics": rows}
    try:
        claim = claim_folder(out, ILC_OWNER.job, ILC_OWNER.identity, overwrite=overwrite, legacy=ILC_LEGACY,
                             adopt_legacy=True)
    except OutputFolderError as e:  # another process took the folder meanwhile
        ap.exit(2, f"{ap.prog}: error: {e}\n")
    with claim:
        path = atomic_write_json(out / f"ilc_{a.scenario}_{a.base}.json", result)
    for r in rows:
        flag = "  (left the bounds)" if r["violated"] else ""
        print(f"iteration {r['iteration']:3d}  seed {r['seed']}  Az = {r[AZ] * 1e6:9.2f} um{flag}")
    print(f"{wall:.1f} s; saved {path}")
    return result


if __name__ == "__main__":
    main()
