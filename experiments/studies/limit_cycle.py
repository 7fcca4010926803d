"""What a residual agent's off-distribution failure looks like: one episode, agent against loop.

    python -m experiments.studies.limit_cycle --run results/B/runs/GROUP/seedN --draw 50015
        [--family envelope-ood] [--window 0.1] [--from 6.0] [--to 8.5] [--out FILE.json]

Plays draw ``--draw`` of ``--family`` (the scenario of that seed, noise seeded by it, as
experiments.studies.guard_fresh_draws plays its fresh draws) twice on the run's residual env: with the
run's agent and with a = 0 (its base: on the integral prior, the loop alone). Per window of
``--window`` seconds between ``--from`` and ``--to``: the mean |e| [m] (true error, at the agent
steps) of each, and the agent's mean |a|, the share of its steps at the bounds (|a| >= 0.95) and of
its consecutive steps at opposite bounds (a chatter between the bounds). Prints a Markdown table and
the episode's Az of each; ``--out`` writes the figures as JSON. The study of docs/beyond-the-loop.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from agents.cli_args import int_arg, out_file_arg
from agents.evaluation import RunEvaluator
from hydro_env.atomic import atomic_write_json
from hydro_env.families import FAMILY_NAMES, draw_scenario

AT_BOUND = 0.95  # |a| at or above this counts as at the action's bound


def episode(run: RunEvaluator, sc: Any, seed: int, agent: bool) -> dict[str, np.ndarray]:
    """t [s] at the end of each agent step, the true error e [m] there and the agent's action."""
    env = run.env(sc)
    try:
        obs, _ = env.reset(seed=seed)
        t, e, a = [], [], []
        done = False
        while not done:
            act = run.act(obs) if agent else np.zeros(env.action_space.shape, dtype=np.float32)
            obs, _, term, trunc, info = env.step(act)
            done = term or trunc
            t.append(float(info["t"]))
            e.append(float(info["error"]))
            a.append(float(np.ravel(act)[0]))
    finally:
        env.close()
    return {"t": np.array(t), "e": np.array(e), "a": np.array(a)}


def windows(agent: dict[str, np.ndarray], loop: dict[str, np.ndarray], width: float, t0: float,
            t1: float) -> list[dict[str, float]]:
    rows = []
    for lo in np.arange(t0, t1 - 1e-9, width):
        m = (agent["t"] > lo + 1e-9) & (agent["t"] <= lo + width + 1e-9)
        ml = (loop["t"] > lo + 1e-9) & (loop["t"] <= lo + width + 1e-9)
        if not m.any() or not ml.any():
            continue
        a = agent["a"][m]
        sat = np.abs(a) >= AT_BOUND
        flips = sat[1:] & sat[:-1] & (np.sign(a[1:]) != np.sign(a[:-1]))
        rows.append({"t_s": float(lo), "agent_abs_e_m": float(np.abs(agent["e"][m]).mean()),
                     "loop_abs_e_m": float(np.abs(loop["e"][ml]).mean()),
                     "agent_abs_a": float(np.abs(a).mean()), "at_bound": float(sat.mean()),
                     "opposite_bounds": float(flips.mean()) if len(flips) else 0.0})
    return rows


def steady_az(ep: dict[str, np.ndarray], sc: Any) -> float:
    """Mean |e| over the scenario's steady window, at the agent steps (close to the suites' Az)."""
    lo, hi = sc.steady_window
    m = (ep["t"] > lo + 1e-9) & (ep["t"] <= hi + 1e-9)
    return float(np.abs(ep["e"][m]).mean())


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(prog="python -m experiments.studies.limit_cycle",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--run", type=Path, required=True, help="a run folder (…/runs/GROUP/seedN)")
    ap.add_argument("--draw", type=int_arg(0), required=True, help="the draw's seed")
    ap.add_argument("--family", default="envelope-ood", choices=FAMILY_NAMES)
    ap.add_argument("--window", type=float, default=0.1, help="window width [s]")
    ap.add_argument("--from", dest="t0", type=float, default=6.0, help="first window's start [s]")
    ap.add_argument("--to", dest="t1", type=float, default=8.5, help="last window's end [s]")
    ap.add_argument("--out", type=out_file_arg, default=None)
    a = ap.parse_args(argv)
    if not 0.0 < a.window <= 10.0:
        ap.error(f"--window {a.window!r} is outside the allowed range (0, 10] s")
    if not 0.0 <= a.t0 < a.t1:
        ap.error(f"--from {a.t0!r} and --to {a.t1!r}: need 0 <= from < to [s]")
    run = RunEvaluator(a.run)
    sc = draw_scenario(a.family, a.draw)
    agent, loop = episode(run, sc, a.draw, True), episode(run, sc, a.draw, False)
    res = {"run": str(a.run), "family": a.family, "draw": a.draw, "window_s": a.window,
           "agent_Az_m": steady_az(agent, sc), "loop_Az_m": steady_az(loop, sc),
           "windows": windows(agent, loop, a.window, a.t0, a.t1)}
    print(f"{a.run}, draw {a.draw} of {a.family}: Az {res['agent_Az_m']:.3g} m (agent), "
          f"{res['loop_Az_m']:.3g} m (loop alone)\n")
    print("| t (s) | agent mean abs e (m) | loop mean abs e (m) | agent mean abs a | at a bound | "
          "opposite bounds, consecutive |")
    print("|---|---|---|---|---|---|")
    for w in res["windows"]:
        print(f"| {w['t_s']:.2f} | {w['agent_abs_e_m']:.2e} | {w['loop_abs_e_m']:.2e} | "
              f"{w['agent_abs_a']:.2f} | {w['at_bound']:.2f} | {w['opposite_bounds']:.2f} |")
    if a.out is not None:
        atomic_write_json(a.out, res)
    return res


if __name__ == "__main__":
    main()
