"""Training runs scored on held-out draws of their family: how a setting is chosen without the suites.

    python -m experiments.studies.validation_scores --groups results/A/runs/GROUP [results/B/runs/GROUP ...] \
        [--model final|agent] [--draws 32] [--seed0 40000] [--out FILE]

Every run folder under each group folder (its training seeds) plays one deterministic episode on
each of ``draws`` draws of its training family, seeded ``seed0 + i`` (agents.selection: the draws the
checkpoint selection chooses on, away from the suites' seeds and the training runs'), with its
final model (``--model final``, the default, so runs with and without a selection compare alike) or
its agent (``--model agent``: the selected model where the run has one). The zero action (the
run's prior alone: its base, or the scripted loop on a run with one) plays the same draws once per
group. Per group: each seed's geometric-mean Az [m] over the draws, its ratio to the zero
action's, the violations, the mean over seeds and the worst seed, and the hyperparameters that
differ between the groups, so a sweep reads as one table. Where the agent gains or loses: the
geometric mean over seeds and draws of its Az over the zero action's, on the half of the draws the
zero action tracks best (the easier half: its Az below its median) and on the other half. A
setting chosen by these figures was chosen without looking at the suites.

A finished study; its story is told in ``docs/generalization.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from agents.cli_args import out_file_arg
from hydro_env.atomic import atomic_write_json

MODELS = ("final", "agent")


def run_dirs(group_dir: Path) -> list[Path]:
    """The group's run folders (those holding a config.json), by name."""
    if not group_dir.is_dir():
        raise ValueError(f"{str(group_dir)!r} is not a folder: give a learned group's folder, such as "
                         "results/generalization/runs/SAC")
    runs = sorted(p for p in group_dir.iterdir() if (p / "config.json").is_file())
    if not runs:
        raise ValueError(f"{str(group_dir)!r} holds no run folder (a folder with a config.json): give a "
                         "learned group's folder, such as results/generalization/runs/SAC")
    return runs


def group_scores(group_dir: Path, draws: int, seed0: int, model: str) -> dict[str, Any]:
    from agents.evaluation import RunEvaluator
    from agents.selection import FINAL_MODEL, CheckpointSelection, play_draws, validation_scenarios
    from agents.training import RunConfig

    rule = CheckpointSelection(draws=draws, seed0=seed0)
    rows, zero, family = [], None, None
    for run_dir in run_dirs(group_dir):
        config = RunConfig.read(run_dir / "config.json")
        if config.family is None:
            raise ValueError(f"run {str(run_dir)!r} was not trained on a family: it has no held-out draws")
        if family is None:
            family = config.family
            scenarios = validation_scenarios(family, rule)
        elif config.family != family:
            raise ValueError(f"run {str(run_dir)!r} was trained on {config.family!r}, the group's first "
                             f"run on {family!r}: a group's runs must share the family")
        run = RunEvaluator(run_dir, FINAL_MODEL if model == "final" else None)
        if zero is None:
            zero = play_draws(run, scenarios, rule.seeds, zero=True)
        fig = play_draws(run, scenarios, rule.seeds)
        rows.append({"run": run_dir.name, "seed": config.seed, "geo_mean_Az": fig["geo_mean_Az"],
                     "vs_zero_action": fig["geo_mean_Az"] / zero["geo_mean_Az"] - 1.0,
                     "violations": fig["violations"], "Az": fig["Az"]})
    g = np.array([r["geo_mean_Az"] for r in rows])
    assert zero is not None and family is not None
    log_ratio = np.log(np.array([r["Az"] for r in rows]) / np.array(zero["Az"]))  # (seeds, draws)
    easier = np.array(zero["Az"]) < np.median(zero["Az"])
    return {"group": str(group_dir), "family": family, "hyperparameters": config.hyperparameters.to_dict(),
            "per_seed": rows, "mean_geo_mean_Az": float(g.mean()), "worst_geo_mean_Az": float(g.max()),
            "mean_vs_zero_action": float(g.mean() / zero["geo_mean_Az"] - 1.0),
            "violations": int(sum(r["violations"] for r in rows)),
            "ratio_to_zero_easier_half": float(np.exp(log_ratio[:, easier].mean())),
            "ratio_to_zero_harder_half": float(np.exp(log_ratio[:, ~easier].mean())), "zero_action": zero}


def differing(groups: list[dict[str, Any]]) -> list[str]:
    """The hyperparameter names whose values are not the same in every group."""
    keys = sorted({k for g in groups for k in g["hyperparameters"]})
    return [k for k in keys if len({repr(g["hyperparameters"].get(k)) for g in groups}) > 1]


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--groups", nargs="+", required=True, type=Path,
                    help="learned groups' folders (results/<benchmark>/runs/<group>)")
    ap.add_argument("--model", choices=MODELS, default="final",
                    help="final: every run's model.zip; agent: the selected model where there is one")
    ap.add_argument("--draws", type=int, default=32, help="held-out draws of the family (default 32)")
    ap.add_argument("--seed0", type=int, default=40_000, help="seed of the first draw (default 40000)")
    ap.add_argument("--out", type=out_file_arg, default=None, help="also write the scores to this JSON file")
    args = ap.parse_args(argv)
    try:
        groups = [group_scores(g, args.draws, args.seed0, args.model) for g in args.groups]
    except (FileNotFoundError, ValueError) as e:  # a bad folder or rule: a message, not a traceback
        ap.error(str(e))
    keys = differing(groups)
    result = {"draws": args.draws, "seed0": args.seed0, "model": args.model, "differing": keys,
              "groups": groups}
    for g in groups:
        setting = ", ".join(f"{k}={g['hyperparameters'].get(k)!r}" for k in keys)
        seeds = ", ".join(f"{r['geo_mean_Az']:.3g}" for r in g["per_seed"])
        zero = g["zero_action"]["geo_mean_Az"]
        print(f"{g['group']} ({setting or 'no differing setting'}): geo-mean Az "
              f"{g['mean_geo_mean_Az']:.3g} m (worst seed {g['worst_geo_mean_Az']:.3g}; seeds {seeds}), "
              f"{100 * g['mean_vs_zero_action']:+.1f} % against the zero action's {zero:.3g}, "
              f"{g['violations']} violations; Az / zero action's {g['ratio_to_zero_easier_half']:.2f} on "
              f"the easier half of the draws, {g['ratio_to_zero_harder_half']:.2f} on the harder")
    if args.out is not None:
        atomic_write_json(args.out, result)
        print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
