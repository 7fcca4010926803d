"""The reference-envelope guard (agents.reference_guard): its envelope, where it acts, and what it gives
on off-distribution draws that are not the suite.

    python -m experiments.studies.guard_fresh_draws --runs results/B/runs/GROUP [--draws 32]
        [--family envelope-ood] [--seed0 50000] [--monitor] [--scale K[,K...]] [--out FILE.json]

- The envelope of the family the runs trained on, as the guard measures it.
- Where the guard acts on each frozen suite: per condition the mean weight w over the steady window,
  from the condition's reference alone (no episode is played: w does not depend on the agent).
- Fresh off-distribution draws: ``--draws`` draws of ``envelope-ood`` (seeds 50,000 on: neither the
  suites' nor any seed a run was trained, chosen or tuned on; or of ``--family`` from ``--seed0``,
  e.g. the validation draws of another family, to compare groups trained on different families on
  the same draws), each played once (noise seeded by
  the draw's seed) by C1-AW, by the loop (each run's own prior, a = 0, as agents.selection compares),
  and by each run's agent without the guard, with it (``guarded``) and with the latched guard
  (``latched``: the weight never rises again within an episode). Per agent: the median Az over the loop's
  (mean over seeds and their range), the win rate against the loop, the pairs more than 10 % above
  C1-AW and the worst ratio to it, the episodes that left the bounds where C1-AW did not, and the
  geometric mean of Az over the loop's (agents.selection's figure; mean over seeds and their range).

With ``--monitor`` the guarded agent also plays each draw under the performance monitor
(agents.performance_monitor), once per setting of :data:`MONITOR_MODES` (the settings tried), its
level measured per run on its training family; the output adds each episode's monitor figures.

With ``--scale`` the unguarded agent also plays each draw with its action multiplied by each K in
(0, 1] before the environment takes it (``scaled-K``, agents.residual_scale): a residual of K times
the authority it trained with, deployed without training.

Prints a Markdown summary; ``--out`` writes the figures as JSON. The study of docs/beyond-the-loop.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.cli_args import finish_study, fraction_arg, int_arg, out_file_arg, runs_arg
from agents.evaluation import RunEvaluator, evaluate_policy, scripted_result
from agents.performance_monitor import MONITOR_STAT_KEYS, ErrorLevel, MonitorConfig, MonitoredEnv, error_level
from agents.reference_guard import GuardedEnv, guard_weights, reference_rates
from agents.residual_scale import ScaledEnv
from agents.selection import geometric_mean
from hydro_env.families import FAMILY_NAMES, draw_scenario
from hydro_env.suites import load, load_data

OOD_FAMILY = "envelope-ood"
SEED0 = 50_000
SUITES = ("envelope-v0", "envelope-ood-v0")
BASE = "C1-AW"
WORSE_BY = 0.10


def steady_weight(sc: Any, envelope: Any) -> float:
    """The guard's mean weight over the scenario's steady window."""
    w = guard_weights(reference_rates(sc.reference, sc.duration, envelope.config), envelope)
    t = np.arange(len(w)) * envelope.config.period_s
    return float(w[(t >= sc.steady_window[0]) & (t < sc.steady_window[1])].mean())


def suite_weights(envelope: Any) -> dict[str, Any]:
    out = {}
    for suite in SUITES:
        ids = [c["id"] for c in load_data(suite)["conditions"]]
        w = [steady_weight(sc, envelope) for sc in load(suite)]
        out[suite] = {"weights": dict(zip(ids, w)), "touched": int(sum(x < 1.0 for x in w)),
                      "shut": int(sum(x == 0.0 for x in w)), "conditions": len(w)}
    return out


MODES = ("loop", "agent", "guarded", "latched")
# --monitor: the performance monitor's settings tried (agents.performance_monitor), each a mode of the
# guarded agent under the monitor; "switched": latch, the loop keeps the rest from the first trip
MONITOR_MODES = {
    "monitored": {},  # the defaults: trip 3, probe 0.3 s, keep 0.5, refractory 1 s
    "monitored-trip10": {"trip": 10.0},
    "monitored-probe0.5": {"probe_s": 0.5},
    "monitored-trip5-keep1": {"trip": 5.0, "probe_s": 0.5, "keep": 1.0},
    "switched-trip3": {"trip": 3.0, "latch": True},
    "switched-trip10": {"trip": 10.0, "latch": True},
    "switched-trip20": {"trip": 20.0, "latch": True},
}
RECORDED = ("guard_weight_mean", *MONITOR_STAT_KEYS)


SCALED = "scaled-"


def scaled_mode(k: float) -> str:
    """The mode of the agent at ``k`` times its action (``--scale``)."""
    return f"{SCALED}{k:g}"


def play(run: RunEvaluator, scenarios: list[Any], seeds: list[int], mode: str,
         level: ErrorLevel | None = None) -> list[dict[str, Any]]:
    """One episode per draw: ``mode`` one of :data:`MODES` (loop: a = 0), of :data:`MONITOR_MODES`
    (the guarded agent under the monitor of ``level``) or :func:`scaled_mode` (the unguarded agent's
    action times K)."""
    out = []
    for sc, seed in zip(scenarios, seeds):
        env = run.env(sc)
        if mode.startswith(SCALED):
            env = ScaledEnv(env, float(mode[len(SCALED):]))
        elif mode not in ("loop", "agent"):
            env = GuardedEnv(env, dataclasses.replace(
                run.envelope, config=dataclasses.replace(run.envelope.config, latch=mode == "latched")))
        if mode in MONITOR_MODES:
            env = MonitoredEnv(env, level)
        try:
            (m,) = evaluate_policy(env, None if mode == "loop" else run.act, [seed])
        finally:
            env.close()
        out.append({"Az": float(m["Az"]), "violated": bool(m["violated"]),
                    **{k: float(m[k]) for k in RECORDED if k in m}})
    return out


def figures(az: np.ndarray, viol: np.ndarray, loop: np.ndarray, base: np.ndarray,
            base_viol: np.ndarray) -> dict[str, Any]:
    """Seeds x draws of an agent against the loop (seeds x draws) and C1-AW (draws)."""
    med = np.median(az, axis=1) / np.median(loop, axis=1) - 1.0
    ratio = az / base[None, :]
    geo = np.array([geometric_mean(a / lp) for a, lp in zip(az, loop)]) - 1.0
    return {"geo_mean_vs_loop_seed_mean": float(geo.mean()),  # agents.selection's figure, per seed
            "geo_mean_vs_loop_seed_range": [float(geo.min()), float(geo.max())],
            "median_vs_loop_seed_mean": float(med.mean()), "median_vs_loop_seed_range": [float(med.min()),
                                                                                          float(med.max())],
            "win_rate_vs_loop": float(np.mean(az < loop)),
            "pairs_worse_than_base_by_10pct": int(np.sum(ratio > 1.0 + WORSE_BY)),
            "worst_ratio_to_base": float(ratio.max()), "pairs": int(az.size),
            "bounds_left_where_base_inside": int(np.sum(viol & ~base_viol[None, :]))}


def monitor_levels(run: RunEvaluator) -> dict[str, ErrorLevel]:
    """Each monitor mode's level for ``run``: measured once per distinct measurement setting."""
    out: dict[str, ErrorLevel] = {}
    measured: dict[tuple[Any, ...], float] = {}
    for mode, settings in MONITOR_MODES.items():
        cfg = MonitorConfig(**settings, period_s=run.config.agent_period_s)
        key = (cfg.window_s, cfg.start_s, cfg.draws, cfg.seed0)
        if key not in measured:
            measured[key] = error_level(run.env, run.act, run.config.family, cfg).level_m
        out[mode] = ErrorLevel(measured[key], run.config.family, cfg)
    return out


def fresh_draws(run_dirs: list[Path], n: int, family: str = OOD_FAMILY, seed0: int = SEED0,
                monitor: bool = False, scales: tuple[float, ...] = ()) -> dict[str, Any]:
    seeds = [seed0 + i for i in range(n)]
    scenarios = [draw_scenario(family, s) for s in seeds]
    base = [scripted_result(BASE, sc, s) for sc, s in zip(scenarios, seeds)]
    base_az = np.array([b["Az"] for b in base])
    base_viol = np.array([bool(b["violated"]) for b in base])
    modes = (*MODES, *(MONITOR_MODES if monitor else ()), *(scaled_mode(k) for k in scales))
    per: dict[str, list[list[dict[str, Any]]]] = {m: [] for m in modes}
    levels: list[float] = []
    for d in run_dirs:
        run = RunEvaluator(d, guard=True)
        lv = monitor_levels(run) if monitor else {}
        levels += [lv["monitored"].level_m] if monitor else []
        for mode in per:
            per[mode].append(play(run, scenarios, seeds, mode, lv.get(mode)))
    arr = {m: np.array([[x["Az"] for x in r] for r in per[m]]) for m in per}
    viol = {m: np.array([[x["violated"] for x in r] for r in per[m]]) for m in per}
    weights = [steady_weight(sc, run.envelope) for sc in scenarios]
    return {"family": family, "seeds": seeds, "runs": [str(d) for d in run_dirs],
            "guard_steady_weight": weights, "C1-AW_Az": base_az.tolist(),
            **({"monitor": {"modes": MONITOR_MODES, "level_m": levels,
                            **{f"{m}_{k}": [[x[k] for x in r] for r in per[m]]
                               for m in MONITOR_MODES for k in MONITOR_STAT_KEYS}},
                } if monitor else {}),
            "modes": list(modes),
            **{f"{m}_Az": arr[m].tolist() for m in modes},
            **{m: figures(arr[m], viol[m], arr["loop"], base_az, base_viol) for m in modes}}


def markdown(res: dict[str, Any]) -> str:
    e = res["envelope"]
    lines = [f"Envelope of {e['family']} ({e['config']['draws']} draws from seed {e['config']['seed0']}, "
             f"{e['config']['window_s']:g} s preview): RMS velocity {e['velocity_rms_mps']:.4g} m/s, "
             f"RMS acceleration {e['acceleration_rms_mps2']:.4g} m/s^2.", ""]
    for suite, s in res["suites"].items():
        lines.append(f"- {suite}: the guard acts on {s['touched']} of {s['conditions']} conditions "
                     f"(shut, w = 0 over the whole steady window, on {s['shut']}).")
    f = res["fresh"]
    lines += ["", f"Fresh draws of {f['family']} (seeds {f['seeds'][0]}-{f['seeds'][-1]}), {len(f['runs'])} "
              "seeds:", "", "| row | geo mean vs loop (seed mean [range]) | median vs loop (seed mean "
              "[range]) | win rate vs loop | pairs > 1.1 x C1-AW | worst ratio to C1-AW | bounds left "
              "(C1-AW inside) |",
              "|---|---|---|---|---|---|---|"]
    for row in f.get("modes", MODES):
        x = f[row]
        lo, hi = x["median_vs_loop_seed_range"]
        med = f"{100 * x['median_vs_loop_seed_mean']:+.1f} % [{100 * lo:+.1f}, {100 * hi:+.1f}]"
        glo, ghi = x["geo_mean_vs_loop_seed_range"]
        geo = f"{100 * x['geo_mean_vs_loop_seed_mean']:+.1f} % [{100 * glo:+.1f}, {100 * ghi:+.1f}]"
        lines.append(f"| {row} | {geo} | {med} | {x['win_rate_vs_loop']:.2f} | "
                     f"{x['pairs_worse_than_base_by_10pct']} of {x['pairs']} | "
                     f"{x['worst_ratio_to_base']:.2f} | {x['bounds_left_where_base_inside']} |")
    return "\n".join(lines) + "\n"


def scale_list(text: str) -> tuple[float, ...]:
    """``--scale``'s K[,K...], distinct, each in (0, 1]; argparse reports the error."""
    ks = tuple(fraction_arg(x) for x in text.split(","))
    if len(set(ks)) != len(ks):
        raise argparse.ArgumentTypeError(f"{text!r}: each K once")
    return ks


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(prog="python -m experiments.studies.guard_fresh_draws",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=runs_arg, required=True, help="a group's folder of runs (seed0, ...)")
    ap.add_argument("--draws", type=int_arg(1, 1000), default=32)
    ap.add_argument("--family", default=OOD_FAMILY, choices=FAMILY_NAMES,
                    help=f"the family the draws come from (default {OOD_FAMILY})")
    ap.add_argument("--seed0", type=int_arg(0), default=SEED0,
                    help=f"the first draw's seed (default {SEED0})")
    ap.add_argument("--monitor", action="store_true",
                    help="also play the guarded agent under each performance-monitor setting "
                         "(MONITOR_MODES)")
    ap.add_argument("--scale", type=scale_list, default=(),
                    help="K[,K...] in (0, 1]: also play the unguarded agent at K times its action")
    ap.add_argument("--out", type=out_file_arg, default=None)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    envelope = RunEvaluator(a.runs[0], guard=True).envelope  # the runs' training family's
    res = {"envelope": envelope.to_dict(), "suites": suite_weights(envelope),
           "fresh": fresh_draws(a.runs, a.draws, a.family, a.seed0, a.monitor, a.scale)}
    return finish_study(res, markdown, a.out, t0)


if __name__ == "__main__":
    main()
