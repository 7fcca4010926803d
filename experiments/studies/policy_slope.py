"""How a trained run's deterministic policy depends on one observation field, along its own episodes.

    python -m experiments.studies.policy_slope --run RUN_DIR --field error_mean [--conditions 8] [--out FILE]

(RUN_DIR e.g. results/generalization-error-mean/runs/SAC-residual-ref-error-mean/seed0)

On the first ``--conditions`` conditions of ``--suite`` (envelope-v0), every 10th agent step after
the first 3 s, the finite-difference slope da/dx of the policy in the field (a step of ``--step`` in
the field, the rest of the observation as observed), and the actions' sizes. For a run with the
error-history feature this says how much integral action the agent learned: the scripted loop of
agents.integral_action has slope -k everywhere (k = 6 in results/integral-loop).

A finished study; its story is told in ``docs/generalization.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from agents.cli_args import out_file_arg
from agents.evaluation import RunEvaluator
from hydro_env.atomic import atomic_write_json
from hydro_env.suites import SUITES, load, load_data


def policy_slope(run_dir: str | Path, field: str, suite: str = "envelope-v0", conditions: int = 8,
                 step: float = 0.05, skip_steps: int = 300) -> dict[str, Any]:
    run = RunEvaluator(run_dir)
    slopes, actions = [], []
    for sc, c in list(zip(load(suite), load_data(suite)["conditions"]))[:conditions]:
        env = run.env(sc)
        if field not in env.observation_fields:
            raise ValueError(f"field = {field!r} is not in the run's observation {env.observation_fields!r}")
        i = env.observation_fields.index(field)
        obs, _ = env.reset(seed=int(c["seed"]))
        k, done = 0, False
        while not done:
            a = run.act(obs)
            if k >= skip_steps and k % 10 == 0:
                moved = obs.copy()
                moved[i] += step
                slopes.append(float((run.act(moved) - a)[0]) / step)
                actions.append(float(a[0]))
            obs, _, terminated, truncated, _ = env.step(a)
            done, k = terminated or truncated, k + 1
        env.close()
    s, a = np.array(slopes), np.abs(np.array(actions))
    return {"run": str(run_dir), "field": field, "suite": suite, "conditions": conditions,
            "samples": int(s.size), "slope_median": float(np.median(s)),
            "slope_quartiles": [float(q) for q in np.percentile(s, [25, 75])],
            "abs_action_median": float(np.median(a))}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", required=True, type=Path)
    ap.add_argument("--field", default="error_mean")
    ap.add_argument("--suite", default="envelope-v0", choices=SUITES)
    ap.add_argument("--conditions", type=int, default=8)
    ap.add_argument("--out", type=out_file_arg, default=None,
                    help="also write the figures to this JSON file (checked before the work)")
    a = ap.parse_args(argv)
    if a.conditions < 1:
        ap.error(f"--conditions = {a.conditions}: allowed an integer >= 1")
    try:
        r = policy_slope(a.run, a.field, a.suite, a.conditions)
    except (FileNotFoundError, ValueError) as e:
        ap.error(str(e))
    q1, q3 = r["slope_quartiles"]
    print(f"{r['field']}: slope da/dx median {r['slope_median']:.3g}, quartiles {q1:.3g} to {q3:.3g} "
          f"({r['samples']} samples); median |a| {r['abs_action_median']:.3g}")
    if a.out is not None:
        atomic_write_json(a.out, r)
    return r


if __name__ == "__main__":
    main()
