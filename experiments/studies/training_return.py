"""Does SAC find a better policy than the scripted integral loop on its own training objective?

    python -m experiments.studies.training_return --runs results/generalization-error-mean/runs/GROUP \
        [--draws 16] [--gain 6] [--out FILE]

For each training run of a group (its seedK folders): on ``--draws`` draws of the run's training
family (seeds 30,000 + i, neither the suites' nor the training runs'), one deterministic episode
each of the zero action, the loop a = clip(-k m) (runs without the loop as their prior; on a run
with it, the zero action is the loop) and the agent, all in the run's own environment, so under its
own reward (``reward_window``, ``reward_baseline``). Per policy: the mean reward per agent step (the
quantity SAC maximises, undiscounted) and the median Az over the steady window; per run, the agent's
return minus the loop's, draw by draw. If the agent's return is above the loop's while its Az is
worse, the objective is what differs from the suites' figure; if below, SAC did not find the better
policy its objective holds.

A finished study; its story is told in ``docs/generalization.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from agents.cli_args import out_file_arg
from agents.evaluation import RunEvaluator, evaluate_residual
from agents.integral_action import IntegralLoop
from hydro_env.atomic import atomic_write_json
from hydro_env.families import draw_scenario

DRAW_SEED0 = 30_000


def run_returns(run_dir: Path, draws: int, gain: float) -> dict[str, Any]:
    run = RunEvaluator(run_dir)
    family = run.config.family
    if family is None:
        raise ValueError(f"run {str(run_dir)!r} was not trained on a family")
    on_loop = run.config.hyperparameters.integral_prior_gain > 0.0
    zero = lambda obs: np.zeros(1, dtype=np.float32)  # noqa: E731
    out: dict[str, dict[str, list[float]]] = {}
    for i in range(draws):
        sc = draw_scenario(family, DRAW_SEED0 + i)
        env = run.env(sc)
        policies = {"zero": zero, "agent": run.act}
        if not on_loop:
            policies["loop"] = IntegralLoop(gain).policy(env)
        for name, act in policies.items():
            (m,), _ = evaluate_residual(env, act, [DRAW_SEED0 + i], with_reward=True)
            out.setdefault(name, {"reward": [], "Az": []})
            out[name]["reward"].append(m["mean_reward"])
            out[name]["Az"].append(m["Az"])
        env.close()
    loop = "zero" if on_loop else "loop"
    diff = np.array(out["agent"]["reward"]) - np.array(out[loop]["reward"])
    return {"run": str(run_dir), "on_loop": on_loop, "loop_policy": loop,
            "policies": {k: {"mean_reward": float(np.mean(v["reward"])),
                             "median_Az": float(np.median(v["Az"])), "reward": v["reward"], "Az": v["Az"]}
                         for k, v in out.items()},
            "agent_minus_loop_reward": {"mean": float(diff.mean()), "share_above": float(np.mean(diff > 0))}}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", required=True, type=Path, help="a learned group's folder of seedK runs")
    ap.add_argument("--draws", type=int, default=16)
    ap.add_argument("--gain", type=float, default=6.0, help="the loop's k (results/integral-loop: 6)")
    ap.add_argument("--out", type=out_file_arg, default=None,
                    help="also write the figures to this JSON file (checked before the work)")
    a = ap.parse_args(argv)
    if a.draws < 1:
        ap.error(f"--draws = {a.draws}: allowed an integer >= 1")
    if not 0.0 < a.gain <= 1e4:
        ap.error(f"--gain = {a.gain}: allowed (0, 1e4]")
    if a.out is not None and a.out.is_dir():
        ap.error(f"--out = {str(a.out)!r} is a folder; give the JSON file to write")
    seeds = sorted(p for p in a.runs.glob("seed*") if (p / "config.json").is_file())
    if not seeds:
        ap.error(f"--runs = {str(a.runs)!r} holds no seedK run folders")
    res = []
    for d in seeds:
        try:
            r = run_returns(d, a.draws, a.gain)
        except (FileNotFoundError, ValueError) as e:
            ap.error(str(e))
        p = r["policies"]
        loop = r["loop_policy"]
        print(f"{d.name}: mean reward per step: zero {p['zero']['mean_reward']:.4f}, loop "
              f"{p[loop]['mean_reward']:.4f}, agent {p['agent']['mean_reward']:.4f} (agent above the loop "
              f"on {100 * r['agent_minus_loop_reward']['share_above']:.0f} % of draws); median Az: zero "
              f"{p['zero']['median_Az']:.3g}, loop {p[loop]['median_Az']:.3g}, agent "
              f"{p['agent']['median_Az']:.3g} m")
        res.append(r)
    out = {"runs": str(a.runs), "draws": a.draws, "draw_seeds": [DRAW_SEED0, DRAW_SEED0 + a.draws - 1],
           "gain": a.gain, "per_run": res}
    if a.out is not None:
        atomic_write_json(a.out, out)
    return out


if __name__ == "__main__":
    main()
