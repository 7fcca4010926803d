"""How much chance decides the off-distribution tail: each fresh draw replayed under other noise seeds.

    python -m experiments.studies.tail_sensitivity --runs results/B/runs/GROUP [--draws 32]
        [--family envelope-ood] [--seed0 50000] [--noise 4] [--guard] [--scale K] [--scripted NAME]
        [--suite envelope-ood-v0] [--out FILE.json]

Issue 33's last goal counts the (seed, condition) pairs more than 10 % above C1-AW, each played once,
with the condition's one noise seed. Whether a pair fails can turn on a perturbation far below the
noise: an agent's failures off its training plants are limit cycles that an episode falls into or not.
This study measures it. Each draw of ``--family`` (seeds ``--seed0`` on; by default envelope-ood from
50,000, the fresh draws of experiments.studies.guard_fresh_draws) is played ``--noise`` times, the
measurement noise seeded s + NOISE_STRIDE j for j = 0 .. noise - 1 (j = 0 is that study's episode),
by C1-AW, by the loop (each run's a = 0; for a group on the MPC, the MPC: ``base`` names it, and the
figures keep the key ``loop``) and by each run's agent (under the reference-envelope guard
with ``--guard``; its action times K with ``--scale``: agents.residual_scale), and by
each ``--scripted`` controller (e.g. MPC: one row of draws, not of pairs). A controller's pair
fails on noise seed j when its Az is more than 10 % above C1-AW's on the same noise seed.

C1-AW's spread (its largest Az over its smallest on a draw's noise seeds) says how much the
yardstick itself moves. Per controller: the pairs failing on the first noise seed (what one
evaluation counts), on at least one and on every one; the expected number of failing pairs (the sum
of each pair's share of failing noise seeds); and the chance that one evaluation of the draws sees
no failing pair, were the pairs independent (the product of 1 - share). Prints a Markdown summary,
with each draw where some pair fails; ``--out`` writes the figures and every episode's Az as JSON.
With ``--suite``, a frozen suite's first ``--draws`` conditions are replayed instead, each from its
own seed (noise seed j = 0 is the suite's episode, the one its row on the board scores): whether
a pair the board counts as failing fails by chance. This reads the suite after it was judged; no
setting is chosen on it. A study of docs/beyond-the-loop.md.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.cli_args import finish_study, fraction_arg, int_arg, out_file_arg, runs_arg
from agents.controller import CONTROLLERS
from agents.evaluation import RunEvaluator, evaluate_policy, scripted_result
from agents.suite_evaluation import suite_conditions
from hydro_env.families import FAMILY_NAMES, draw_scenario
from hydro_env.suites import SUITES

OOD_FAMILY = "envelope-ood"
SEED0 = 50_000
NOISE_STRIDE = 100_003  # noise seed s + stride j: away from every draw seed range used (40k-81k)
BASE = "C1-AW"
WORSE_BY = 0.10


def tail_figures(ratio: np.ndarray) -> dict[str, Any]:
    """``ratio``: runs x draws x noise seeds of Az over C1-AW's on the same noise seed."""
    fail = ratio > 1.0 + WORSE_BY
    share = fail.mean(axis=2)
    return {"pairs": int(share.size), "noise_seeds": int(ratio.shape[2]),
            "failing_first_seed": int(fail[:, :, 0].sum()),
            "failing_any_seed": int(fail.any(axis=2).sum()),
            "failing_every_seed": int(fail.all(axis=2).sum()),
            "expected_failing": float(share.sum()),
            "chance_none_failing": float(np.prod(1.0 - share)),
            "worst_ratio": float(ratio.max()),
            "failing_share": share.tolist()}


def sensitivity(run_dirs: list[Path], n: int, noise: int, family: str = OOD_FAMILY, seed0: int = SEED0,
                guard: bool = False, scale: float = 1.0, scripted: tuple[str, ...] = (),
                suite: str | None = None) -> dict[str, Any]:
    """The figures of the module docstring; with ``suite``, its first n conditions in place of family
    draws, each seeded with its own seed (so noise seed j = 0 is the suite's episode)."""
    conditions = None
    if suite is None:
        seeds = [seed0 + i for i in range(n)]
        scenarios = [draw_scenario(family, s) for s in seeds]
    else:
        scenarios, records = suite_conditions(suite, n)
        seeds = [int(c["seed"]) for c in records]
        conditions = [c["id"] for c in records]
    noise_seeds = [[s + NOISE_STRIDE * j for j in range(noise)] for s in seeds]
    base = np.array([[scripted_result(BASE, sc, ns)["Az"] for ns in nss]
                     for sc, nss in zip(scenarios, noise_seeds)])
    loop, agent = [], []
    for d in run_dirs:
        run = RunEvaluator(d, guard=guard, scale=scale)
        lp, ag = [], []
        for sc, nss in zip(scenarios, noise_seeds):
            env = run.env(sc)
            try:
                lp.append([m["Az"] for m in evaluate_policy(env, None, nss)])
            finally:
                env.close()
            ag.append([m["Az"] for m in run.evaluate(sc, nss)])
        loop.append(lp)
        agent.append(ag)
    loop_az, agent_az = np.array(loop), np.array(agent)
    others = {}
    for name in scripted:  # one controller: 1 x draws x noise seeds
        az = np.array([[[scripted_result(name, sc, ns)["Az"] for ns in nss]
                        for sc, nss in zip(scenarios, noise_seeds)]])
        others[name] = {"Az": az[0].tolist(), **tail_figures(az / base[None])}
    where = {"family": family} if suite is None else {"suite": suite, "conditions": conditions}
    return {**where, "draw_seeds": seeds, "noise_stride": NOISE_STRIDE, "guard": guard,
            "base": base_name(run_dirs[0]),
            "scale": scale, "scripted": others, "runs": [str(d) for d in run_dirs],
            "C1-AW_Az": base.tolist(), "loop_Az": loop_az.tolist(), "agent_Az": agent_az.tolist(),
            "loop": tail_figures(loop_az / base[None]), "agent": tail_figures(agent_az / base[None])}


def base_name(run_dir: Path) -> str:
    """What a run's a = 0 plays (the rows ``loop`` of the figures): the integral loop on its base
    controller, or the base alone (the MPC)."""
    from agents.training import RunConfig

    hp = RunConfig.read(Path(run_dir) / "config.json").hyperparameters
    return f"{hp.base_controller} + integral loop" if hp.integral_prior_gain > 0.0 else hp.base_controller


def markdown(res: dict[str, Any]) -> str:
    where = (f"conditions of {res['suite']}" if "suite" in res else
             f"draws of {res['family']} (seeds {res['draw_seeds'][0]}-{res['draw_seeds'][-1]})")
    lines = [f"{len(res['draw_seeds'])} {where}, {res['agent']['noise_seeds']} noise seeds each, "
             f"{len(res['runs'])} runs{' (guarded)' if res['guard'] else ''}, the agent's action times "
             f"{res.get('scale', 1.0):g}:", "",
             "| row | pairs > 1.1 x C1-AW, first noise seed | on at least one | on every one | expected | "
             "chance of none | worst ratio |", "|---|---|---|---|---|---|---|"]
    zero = f"{res.get('base', 'loop')} (a = 0)"
    for row, f in ((zero, res["loop"]), ("agent", res["agent"]), *res.get("scripted", {}).items()):
        lines.append(f"| {row} | {f['failing_first_seed']} of {f['pairs']} | {f['failing_any_seed']} | "
                     f"{f['failing_every_seed']} | {f['expected_failing']:.2f} | "
                     f"{f['chance_none_failing']:.3f} | {f['worst_ratio']:.2f} |")
    base = np.array(res["C1-AW_Az"])  # draws x noise seeds
    spread = base.max(axis=1) / base.min(axis=1)
    lines += ["", f"C1-AW's own Az over the noise seeds of one draw: largest over smallest up to "
              f"{spread.max():.2f} (median over draws {np.median(spread):.2f})."]
    loop = np.array(res["loop"]["failing_share"])[0]  # the loop is each run's a = 0: one per draw
    agent = np.array(res["agent"]["failing_share"])
    lines += ["", "Draws where a pair fails on some noise seed (share of noise seeds failing: the loop; "
              "each run's agent):", "", "| draw seed | loop | agent, by run |", "|---|---|---|"]
    names = res.get("conditions") or res["draw_seeds"]  # a suite's draws by their condition ids
    for i, name in enumerate(names):
        if loop[i] > 0.0 or agent[:, i].max() > 0.0:
            lines.append(f"| {name} | {loop[i]:.2f} | {', '.join(f'{x:.2f}' for x in agent[:, i])} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(prog="python -m experiments.studies.tail_sensitivity",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=runs_arg, required=True, help="a group's folder of runs (seed0, ...)")
    ap.add_argument("--draws", type=int_arg(1, 1000), default=32)
    ap.add_argument("--family", default=OOD_FAMILY, choices=FAMILY_NAMES)
    ap.add_argument("--seed0", type=int_arg(0), default=SEED0)
    ap.add_argument("--noise", type=int_arg(1, 100), default=4, help="noise seeds per draw (default 4)")
    ap.add_argument("--guard", action="store_true", help="the agent under the reference-envelope guard")
    ap.add_argument("--scale", type=fraction_arg, default=1.0, help="K in (0, 1]: the agent's action times K")
    ap.add_argument("--scripted", action="append", default=[], choices=CONTROLLERS, metavar="NAME",
                    help="also a scripted controller, e.g. MPC (repeatable): one row of draws")
    ap.add_argument("--suite", default=None, choices=SUITES,
                    help="a frozen suite's first --draws conditions instead of family draws")
    ap.add_argument("--out", type=out_file_arg, default=None)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    res = sensitivity(a.runs, a.draws, a.noise, a.family, a.seed0, a.guard, a.scale, tuple(a.scripted),
                      a.suite)
    return finish_study(res, markdown, a.out, t0)


if __name__ == "__main__":
    main()
