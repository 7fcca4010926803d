"""What the integral loop leaves on the training family, and whether the error-activity feature sees it.

    python -m experiments.studies.error_activity [--draws 32] [--out FILE.json]

The scripted loop (C1-AW + integral loop, the committed gain, tau = 1 s, 5 Hz) plays one episode on
each of the loop's tuning draws of ``envelope-random`` (seeds 30,000 on: neither the validation draws
of agents.selection nor the suites). Per draw, over the steady window:

- Az, and the frequencies below which 50 % and 90 % of the true error's power lies;
- the share of Az left after a least-squares fit of the error on the reference's velocity, its
  acceleration and tanh(20 x the velocity feature) with a constant (what a feedforward on the
  reference's derivatives could remove at best, held per agent step);
- the error-activity feature h (agents.residual, ``error_activity_s`` = 0.05 s, window 0.5 s) that
  an agent would observe: its 5 % and 90 % quantiles over the agent steps from 2 s on.

Then, per family (example3-random: the nominal plant; mismatch-random), the ranges of these. Prints
a Markdown table; ``--out`` writes the figures as JSON. The study of ``docs/beyond-the-loop.md``.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np

from agents.cli_args import int_arg, out_file_arg
from agents.integral_action import IntegralLoop
from agents.residual import ERROR_ACTIVITY_FIELD
from agents.sac import loop_config
from agents.training import residual_env
from hydro_env.atomic import atomic_write_json

SEED0 = 30_000
FAMILY = "envelope-random"
LOOP_SUMMARY = "results/integral-loop/summary.json"


def draw_figures(env: Any, act: Any, seed: int) -> dict[str, Any]:
    obs, _ = env.reset(seed=seed)
    sc = env.base_env.scenario
    fields = env.observation_fields
    i_v, i_a, i_h = fields.index("dyd"), fields.index("ddyd"), fields.index(ERROR_ACTIVITY_FIELD)
    err, feats, h = [], [], []
    done = False
    while not done:
        x = [1.0, float(obs[i_v]), float(obs[i_a]), float(np.tanh(20.0 * obs[i_v]))]
        obs, _, terminated, truncated, _ = env.step(act(obs))
        err.extend(env.last_block[:, 0])
        feats.extend([x] * len(env.last_block))
        h.append(float(obs[i_h]))
        done = terminated or truncated
    e, X = np.asarray(err), np.asarray(feats)
    t = np.arange(1, len(e) + 1) * sc.control_period
    w0, w1 = sc.steady_window
    sel = (t >= w0) & (t <= w1)
    es = e[sel]
    az = float(np.mean(np.abs(es)))
    theta, *_ = np.linalg.lstsq(X[sel], es, rcond=None)
    power = np.abs(np.fft.rfft(es - es.mean())) ** 2
    freq = np.fft.rfftfreq(len(es), sc.control_period)
    cum = np.cumsum(power) / power.sum()
    steady_h = np.asarray(h)[int(round(w0 / env.agent_period)):]
    return {"seed": seed, "family": sc.name, "Az": az,
            "f50_hz": float(freq[np.searchsorted(cum, 0.5)]),
            "f90_hz": float(freq[np.searchsorted(cum, 0.9)]),
            "Az_left_by_feedforward": float(np.mean(np.abs(es - X[sel] @ theta)) / az),
            "h_p05": float(np.quantile(steady_h, 0.05)), "h_p90": float(np.quantile(steady_h, 0.9))}


def study(draws: int) -> dict[str, Any]:
    loop = json.loads(open(LOOP_SUMMARY, encoding="utf-8").read())
    cfg = loop_config(loop["base"], loop["meta"]["tau_s"], loop["meta"]["filter_hz"],
                      error_activity_s=0.05, error_activity_window_s=0.5)
    env = residual_env("sac-residual-ref", None, cfg, family=FAMILY)
    act = IntegralLoop(float(loop["gain"])).policy(env)
    rows = [draw_figures(env, act, SEED0 + i) for i in range(draws)]
    env.close()
    families = {}
    for fam in sorted({r["family"] for r in rows}):
        rs = [r for r in rows if r["family"] == fam]
        families[fam] = {k: [float(min(r[k] for r in rs)), float(max(r[k] for r in rs))]
                         for k in ("Az", "f50_hz", "f90_hz", "Az_left_by_feedforward", "h_p05", "h_p90")}
        families[fam]["draws"] = len(rs)
    return {"family": FAMILY, "seeds": [SEED0, SEED0 + draws - 1], "gain": float(loop["gain"]),
            "draws": rows, "families": families}


def markdown(r: dict[str, Any]) -> str:
    lines = ["| family (draws) | Az (m) | 50 % / 90 % of the error's power below (Hz) | Az left by a "
             "feedforward fit | h, 5 % quantile | h, 90 % quantile |", "|---|---|---|---|---|---|"]
    def rng(f: dict[str, Any], key: str, fmt: str) -> str:
        return f"{f[key][0]:{fmt}} - {f[key][1]:{fmt}}"

    for fam, f in r["families"].items():
        lines.append(f"| {fam} ({f['draws']}) | {rng(f, 'Az', '.2g')} | {rng(f, 'f50_hz', '.1f')} / "
                     f"{rng(f, 'f90_hz', '.1f')} | {rng(f, 'Az_left_by_feedforward', '.2f')} | "
                     f"{rng(f, 'h_p05', '.3f')} | {rng(f, 'h_p90', '.3f')} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--draws", type=int_arg(1, 1000), default=32, help="draws of the family (default 32)")
    # checked at parse time, before any work (agents.cli_args): a folder, or a path under a file, is refused
    ap.add_argument("--out", type=out_file_arg, default=None, help="the JSON file to write")
    a = ap.parse_args(argv)
    r = study(a.draws)
    print(markdown(r))
    if a.out is not None:
        atomic_write_json(a.out, r)
    return r


if __name__ == "__main__":
    main()
