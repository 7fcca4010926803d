"""C1 over its whole envelope: the basin of the paper's C1, its open choices, and C1-AW (issue 11).

    python -m experiments.studies.basin --out results/basin [--no-figures] [--no-suites]

writes DIR/basin.json, DIR/summary.txt (the figures below in one page) and PNG figures:
- ``starts``: N_STARTS starts y0 spread over the bound interval at t = 0 with 5 % margins, on
  example1, example2, example3 and mismatch, for C1 and C1-AW;
- ``reference_sweep``: mismatch with yd = 0.01 sin(omega t + phase)(1 - e^-t), omega in OMEGAS, phase in
  PHASES, at the 1 ms and the 0.1 ms control period;
- ``long``: mean |e| per 10 s window over LONG_S-long episodes, with the variants that test why C1
  leaves its 10 s regime (the paper's shrinking w_i(t), l(t));
- ``choices``: the starts again with each alternative of the paper's open choices (filters' initial
  states, discretisation of the auxiliary system, the g3 guard), each beside what it does to
  Example 1's Table 2 row and Example 2's e(tP);
- ``aw_ablation``: C1-AW with each of its settings removed, over the same starts;
- ``suites``: C1 and C1-AW on envelope-v0 and envelope-ood-v0 (experiments.evaluate's definitions).

"Holds" at a start means: no violation, complete episode, and Az over the steady window within
HOLD_FACTOR (2) times the Az of the same controller from y0 = 0. Deterministic: noise from seed 0.

A finished study; its story is told in ``docs/c1-envelope.md``.
"""

from __future__ import annotations

import argparse
import math
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.c1 import S_M3, S_N2, C1Params, c1_aw_params
from agents.cli_args import OutPathError, check_out_dir
from agents.controller import make_controller
from agents.output_folder import OutputFolderError, claim_folder
from agents.rollout import L_E, L_T, L_U, Trajectory, rollout
from hydro_env.atomic import atomic_write_json, atomic_write_text
from hydro_env.metrics import tracking_indices
from hydro_env.reference import SineReference
from hydro_env.scenario import Scenario
from hydro_env.scenarios import make_scenario

SEED = 0
N_STARTS = 17
MARGIN = 0.05  # of F1(0) + F2(0), left free at each end of the bound interval
HOLD_FACTOR = 2.0
SWEEP_FACTOR = 3.0
START_SCENARIOS = ("example1", "example2", "example3", "mismatch")
OMEGAS = tuple(f * math.pi for f in (0.5, 0.75, 1.0, 1.25, 1.5))
PHASES = (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi)
LONG_S = 600.0
LONG_C1_S = 120.0
WINDOW_S = 10.0

# the paper's open choices: the alternatives to C1's defaults (C1Params fields)
CHOICES: dict[str, dict[str, Any]] = {
    "default": {},
    "filters_start_at_zero": {"filters_start_at_input": False},
    "implicit_nu_step": {"implicit_nu": True},
    "g3_floor_1e-2": {"min_drop_fraction": 1e-2},
    "g3_floor_1e-5": {"min_drop_fraction": 1e-5},
}
# C1-AW with one setting put back to the paper's
AW_ABLATION: dict[str, dict[str, Any]] = {
    "C1-AW": {},
    "aux_gain_0.3": {"saturation_aux_gain": 0.3},
    "aux_gain_0.1": {"saturation_aux_gain": 0.1},
    "no_aux_drive": {"saturation_aux_gain": 0.0},
    "no_freeze": {"freeze_saturated": False},
    "no_cap": {"estimate_cap": math.inf},
    "no_floors": {"w_floor": 0.0, "l_floor": 0.0},
    "explicit_nu": {"implicit_nu": False},
    "plus_hold_limit_0.3": {"robust_hold_gain": 0.3},
    "plus_saturated_clock_0": {"saturated_clock_rate": 0.0},
    "plus_limited_filter_inputs": {"velocity_limit": 0.5, "acceleration_limit": 25.0},
    "final_gain_halved": {"bf": 0.2},
    "N_gain_30_paper": {"g11": 30.0, "g21": 30.0},
    "N_gain_5": {"g11": 5.0, "g21": 5.0},
    "no_N_adaptation": {"g11": 0.0, "g21": 0.0},
}
# the ablations also run over the long episodes (600 s each) and envelope-v0
AW_ABLATION_LONG = ("no_floors", "no_cap", "explicit_nu")
AW_ABLATION_SUITE = ("C1-AW", "aux_gain_0.1", "no_freeze", "explicit_nu", "no_cap",
                     "plus_hold_limit_0.3", "final_gain_halved", "N_gain_30_paper", "N_gain_5",
                     "no_N_adaptation")
N_FINE_STARTS = 33  # C1-AW on example3 and mismatch again, on a finer grid
# why C1 leaves its 10 s regime: the paper's C1 and C1 with one sampling-related change
LONG_VARIANTS: dict[str, dict[str, Any]] = {
    "C1": {},
    "C1_w_l_floored": {"w_floor": 8.0, "l_floor": 5.0},
    "C1_hold_limited": {"robust_hold_gain": 0.3},
    "C1_floored_and_hold_limited": {"w_floor": 8.0, "l_floor": 5.0, "robust_hold_gain": 0.3},
    "C1_estimates_capped": {"estimate_cap": 100.0},
}


def starts(sc: Scenario, n: int = N_STARTS) -> list[float]:
    """n starts from -F1(0) to F2(0), leaving MARGIN of F1(0) + F2(0) free at each end."""
    f1, _, f2, _ = sc.bounds(0.0)
    m = MARGIN * (f1 + f2)
    return [float(y) for y in np.linspace(-f1 + m, f2 - m, n)]


def _controller(name: str, sc: Scenario, **gains: Any):
    return make_controller(name, sc, **gains)


def run_record(tr: Trajectory, sc: Scenario) -> dict[str, Any]:
    """Az, Mz over the steady window (None if the episode ended early), the end and the command."""
    n_full = int(round(sc.duration / sc.control_period))
    rec: dict[str, Any] = {"violated": bool(tr.violated), "complete": tr.n_steps == n_full,
                           "Az": None, "Mz": None}
    if rec["complete"]:
        ind = tracking_indices(tr[L_T], tr[L_E], sc.steady_window)
        rec["Az"], rec["Mz"] = float(ind["Az"]), float(ind["Mz"])
    else:
        rec["ended_at_s"] = float(tr[L_T][-1])
    rec["mean_abs_u_V"] = float(np.mean(np.abs(tr[L_U])))
    rec["states_finite"] = bool(np.isfinite(tr.diag[: tr.n_steps + 1]).all())
    return rec


def holds(rec: dict[str, Any], az_ref: float | None, factor: float) -> bool:
    return (rec["complete"] and not rec["violated"] and rec["Az"] is not None and az_ref is not None
            and rec["Az"] <= factor * az_ref)


def start_sweep(name: str, sc: Scenario, ys: list[float], **gains: Any) -> dict[str, Any]:
    c = _controller(name, sc, **gains)
    ref = run_record(rollout(c, sc, seed=SEED, y0=0.0), sc)
    runs = []
    for y0 in ys:
        rec = run_record(rollout(c, sc, seed=SEED, y0=y0), sc)
        rec["y0_m"] = y0
        rec["holds"] = holds(rec, ref["Az"], HOLD_FACTOR)
        runs.append(rec)
    held = [r["y0_m"] for r in runs if r["holds"]]
    return {"Az_y0_0": ref["Az"], "runs": runs, "n_holds": len(held), "n_starts": len(runs),
            "held_starts_m": held, "n_violated": sum(r["violated"] for r in runs),
            "worst_Az_over_y0_0": _worst_ratio(runs, ref["Az"])}


def _worst_ratio(runs: list[dict[str, Any]], az_ref: float | None) -> float | None:
    """Largest Az / Az(y0 = 0) over the runs; inf if one ended early."""
    if az_ref is None:
        return None
    vals = [math.inf if r["Az"] is None else r["Az"] / az_ref for r in runs]
    return float(max(vals))


def reference_sweep(name: str, period: float, **gains: Any) -> dict[str, Any]:
    sc0 = make_scenario("mismatch", control_period=period)
    nominal = run_record(rollout(_controller(name, sc0, **gains), sc0, seed=SEED), sc0)
    grid = []
    for om in OMEGAS:
        for ph in PHASES:
            sc = sc0.with_overrides(reference=SineReference(0.01, om, ph))
            rec = run_record(rollout(_controller(name, sc, **gains), sc, seed=SEED), sc)
            rec.update(omega_rad_s=om, phase_rad=ph, holds=holds(rec, nominal["Az"], SWEEP_FACTOR))
            grid.append(rec)
    return {"control_period_s": period, "Az_nominal": nominal["Az"], "grid": grid,
            "n_holds": sum(r["holds"] for r in grid), "n": len(grid),
            "worst_Az_over_nominal": _worst_ratio(grid, nominal["Az"])}


def window_means(tr: Trajectory, window: float = WINDOW_S) -> list[float | None]:
    """Mean |e| over consecutive windows; None where the episode had ended."""
    t, e = tr[L_T], np.abs(tr[L_E])
    n_win = int(round(t[-1] / window)) if tr.n_steps else 0
    out: list[float | None] = []
    for i in range(n_win):
        sel = (t >= i * window) & (t < (i + 1) * window)
        out.append(float(e[sel].mean()) if np.any(sel) else None)
    return out


def long_run(name: str, scenario: str, duration: float, **gains: Any) -> dict[str, Any]:
    sc = make_scenario(scenario, duration=duration, steady_window=(2.0, 10.0))
    tr = rollout(_controller(name, sc, **gains), sc, seed=SEED)
    t, e = tr[L_T], np.abs(tr[L_E])
    sel = (t >= 2.0) & (t <= 10.0)
    base = float(e[sel].mean())
    wins = window_means(tr)
    later = [w for w in wins[1:] if w is not None]
    ratio = max(later) / base if later else None
    # first window whose mean |e| exceeds twice the 2-10 s value: when the 10 s regime is left
    left = next((i * WINDOW_S for i, w in enumerate(wins) if i >= 1 and (w is None or w > 2 * base)), None)
    return {"duration_s": duration, "mean_abs_e_2_10_s": base, "window_means": wins,
            "worst_window_over_2_10_s": ratio, "regime_left_at_s": left,
            "complete": tr.n_steps == sc.n_steps, "violated": bool(tr.violated),
            "M3_end": float(tr.diag[tr.n_steps, S_M3]), "N2_end": float(tr.diag[tr.n_steps, S_N2])}


def reproduction_check(**gains: Any) -> dict[str, Any]:
    """Example 1's C1 row (Mz, Az over 4-10 s) and Example 2's |e(tP)| over its eight starts."""
    s1 = make_scenario("example1")
    r1 = run_record(rollout(make_controller("C1", s1, **gains), s1), s1)
    s2 = make_scenario("example2")
    c = make_controller("C1", s2, **gains)
    e_tp, viol = [], 0
    for y0 in (-0.45, -0.3, -0.15, 0.0, 0.1, 0.25, 0.4, 0.55):
        tr = rollout(c, s2, y0=y0)
        k = int(round(1.0 / s2.control_period))
        e_tp.append(abs(float(tr[L_E][k])) if k <= tr.n_steps else math.inf)
        viol += int(tr.violated)
    return {"example1_C1_Mz": r1["Mz"], "example1_C1_Az": r1["Az"],
            "example2_max_abs_e_tP": max(e_tp), "example2_violations": viol}


def suite_failures(suite: str, name: str = "C1-AW", **gains: Any) -> dict[str, Any]:
    """Controller ``name`` with ``gains`` on a suite, judged as experiments.evaluate judges."""
    from agents.evaluation import episode_metrics
    from agents.suite_evaluation import is_failed
    from hydro_env.suites import load, load_data

    failed, az = [], []
    for sc, cond in zip(load(suite), load_data(suite)["conditions"]):
        tr = rollout(make_controller(name, sc, **gains), sc, seed=cond["seed"])
        n = tr.n_steps
        m = episode_metrics(tr.log[1:n + 1, L_T], tr.log[1:n + 1, L_E], tr.log[:n, L_U], sc, tr.violated)
        az.append(m["Az"])
        if is_failed(m, tr.status, sc):
            failed.append(cond["id"])
    return {"failure_rate": len(failed) / len(az), "median_Az": float(np.median(az)), "failed_ids": failed}


def suites_check(controllers: tuple[str, ...] = ("C1", "C1-AW")) -> dict[str, Any]:
    from agents.suite_evaluation import evaluate_suite

    out: dict[str, Any] = {}
    for suite in ("envelope-v0", "envelope-ood-v0"):
        summ = evaluate_suite(suite, list(controllers))
        out[suite] = summ["aggregate"]
        worst = {}
        for c in controllers:
            failed = [cond["id"] for cond in summ["conditions"] if cond["results"][c]["failed"]]
            worst[c] = failed
        out[suite + "_failed_ids"] = worst
    return out


# ------------------------------------------------------------------------------------------ figures
def figures(res: dict[str, Any], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hydro_env.atomic import atomic_write

    names = []

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        atomic_write(out / name, lambda tmp: fig.savefig(tmp, dpi=90, format="png"))
        plt.close(fig)
        names.append(name)

    fig, axes = plt.subplots(1, len(START_SCENARIOS), figsize=(14, 3.6), squeeze=False)
    axes = axes[0]
    for ax, scn in zip(axes, START_SCENARIOS):
        for ctrl, mk in (("C1", "o-"), ("C1-AW", "s--")):
            runs = res["starts"][scn][ctrl]["runs"]
            ys = [r["y0_m"] for r in runs]
            az = [r["Az"] if r["Az"] is not None else np.nan for r in runs]
            ax.semilogy(ys, az, mk, ms=4, label=ctrl)
            ended = [r["y0_m"] for r in runs if r["Az"] is None]
            if ended:
                ax.plot(ended, [ax.get_ylim()[1]] * len(ended), "kx", label="ended (bound)")
        ax.set_title(scn)
        ax.set_xlabel("y0 (m)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("Az over the steady window (m)")
    axes[0].legend(fontsize=7)
    save(fig, "basin_starts.png")

    fig, axes = plt.subplots(1, 4, figsize=(14, 3.4))
    for ax, key in zip(axes, ("C1_1ms", "C1-AW_1ms", "C1_0.1ms", "C1-AW_0.1ms")):
        sw = res["reference_sweep"][key]
        mat = np.full((len(OMEGAS), len(PHASES)), np.nan)
        for r in sw["grid"]:
            i = int(np.argmin([abs(r["omega_rad_s"] - o) for o in OMEGAS]))
            j = int(np.argmin([abs(r["phase_rad"] - p) for p in PHASES]))
            mat[i, j] = np.log10(r["Az"] / sw["Az_nominal"]) if r["Az"] is not None else 3.0
        im = ax.imshow(mat, origin="lower", vmin=-0.5, vmax=3.0, cmap="viridis", aspect="auto")
        ax.set_xticks(range(len(PHASES)), [f"{p / math.pi:g}pi" for p in PHASES])
        ax.set_yticks(range(len(OMEGAS)), [f"{o / math.pi:g}pi" for o in OMEGAS])
        ax.set_xlabel("phase (rad)")
        ax.set_title(key, fontsize=9)
    axes[0].set_ylabel("omega (rad/s)")
    fig.colorbar(im, ax=axes, label="log10 Az / nominal Az")
    names.append("reference_sweep.png")
    atomic_write(out / "reference_sweep.png", lambda tmp: fig.savefig(tmp, dpi=90, format="png"))
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(12, 3.6))
    for ax, scn in zip(axes, ("example3", "mismatch")):
        for label, rec in res["long"][scn].items():
            w = [np.nan if v is None else v for v in rec["window_means"]]
            ax.semilogy(WINDOW_S * (np.arange(len(w)) + 0.5), w, label=label, lw=1)
        ax.set_title(f"{scn}: mean |e| per 10 s window")
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("mean |e| (m)")
    save(fig, "long_runs.png")
    return names


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, type=Path, help="output directory")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--no-suites", action="store_true", help="skip envelope-v0 / envelope-ood-v0")
    ap.add_argument("--overwrite", action="store_true",
                    help="delete the output of another configuration (or job) in --out first")
    args = ap.parse_args(argv)
    try:  # the folder is this job's (owner.json) and locked while it writes, from the start
        out = check_out_dir(args.out, option="--out", create=False)
        claim = claim_folder(out, "basin", {"figures": not args.no_figures, "suites": not args.no_suites},
                             overwrite=args.overwrite, legacy=("basin.json", "summary.txt", "*.png"))
    except (OutPathError, OutputFolderError) as e:
        ap.error(str(e))
    with claim:
        return _run(args, out)


def _run(args: argparse.Namespace, out: Path) -> dict[str, Any]:
    t0 = time.perf_counter()
    res: dict[str, Any] = {"seed": SEED, "n_starts": N_STARTS, "margin": MARGIN,
                           "hold_factor": HOLD_FACTOR, "sweep_factor": SWEEP_FACTOR}
    timings: dict[str, float] = {}

    t = time.perf_counter()
    res["starts"] = {}
    for scn in START_SCENARIOS:
        sc = make_scenario(scn)
        ys = starts(sc)
        res["starts"][scn] = {c: start_sweep(c, sc, ys) for c in ("C1", "C1-AW")}
    for scn in ("example3", "mismatch"):
        sc = make_scenario(scn)
        res["starts"][scn]["C1-AW_fine"] = start_sweep("C1-AW", sc, starts(sc, N_FINE_STARTS))
    timings["starts_s"] = time.perf_counter() - t

    t = time.perf_counter()
    res["reference_sweep"] = {f"{c}_{lab}": reference_sweep(c, per) for c in ("C1", "C1-AW")
                              for lab, per in (("1ms", 1e-3), ("0.1ms", 1e-4))}
    timings["reference_sweep_s"] = time.perf_counter() - t

    t = time.perf_counter()
    res["long"] = {}
    for scn in ("example3", "mismatch"):
        rec = {lab: long_run("C1", scn, LONG_C1_S, **kw) for lab, kw in LONG_VARIANTS.items()}
        rec["C1-AW"] = long_run("C1-AW", scn, LONG_S)
        res["long"][scn] = rec
    timings["long_s"] = time.perf_counter() - t

    t = time.perf_counter()
    res["choices"] = {}
    for lab, kw in CHOICES.items():
        entry: dict[str, Any] = {"gains": {k: v for k, v in kw.items()}}
        for scn in START_SCENARIOS:
            sc = make_scenario(scn)
            sw = start_sweep("C1", sc, starts(sc), **kw)
            entry[scn] = {k: sw[k] for k in ("n_holds", "n_starts", "held_starts_m", "n_violated",
                                             "Az_y0_0")}
        entry["reproduction"] = reproduction_check(**kw)
        res["choices"][lab] = entry
    timings["choices_s"] = time.perf_counter() - t

    t = time.perf_counter()
    no_suites = args.no_suites
    res["aw_ablation"] = {}
    for lab, kw in AW_ABLATION.items():
        entry = {"gains": {k: (None if v == math.inf else v) for k, v in kw.items()}}
        for scn in ("example2", "example3", "mismatch"):
            sc = make_scenario(scn)
            sw = start_sweep("C1-AW", sc, starts(sc), **kw)
            entry[scn] = {k: sw[k] for k in ("n_holds", "n_starts", "n_violated", "Az_y0_0",
                                             "worst_Az_over_y0_0")}
        sw = reference_sweep("C1-AW", 1e-3, **kw)
        entry["reference_sweep_1ms"] = {k: sw[k] for k in ("n_holds", "n", "worst_Az_over_nominal")}
        if lab in AW_ABLATION_SUITE and not no_suites:
            entry["envelope-v0"] = suite_failures("envelope-v0", **kw)
        if lab in AW_ABLATION_LONG:
            entry["long"] = {scn: {k: v for k, v in long_run("C1-AW", scn, LONG_S, **kw).items()
                                   if k != "window_means"} for scn in ("example3", "mismatch")}
        res["aw_ablation"][lab] = entry
    timings["aw_ablation_s"] = time.perf_counter() - t

    if not args.no_suites:
        t = time.perf_counter()
        res["suites"] = suites_check()
        timings["suites_s"] = time.perf_counter() - t

    figs = [] if args.no_figures else figures(res, out)
    timings["total_s"] = time.perf_counter() - t0
    res["timings"] = timings
    res["machine"] = {"python": platform.python_version(), "processor": platform.processor(),
                      "cpus": __import__("os").cpu_count()}
    res["c1_aw_params"] = {k: (None if isinstance(v, float) and math.isinf(v) else v)
                           for k, v in c1_aw_params().__dict__.items()}
    res["c1_params"] = {k: (None if isinstance(v, float) and math.isinf(v) else v)
                        for k, v in C1Params().__dict__.items()}
    atomic_write_json(out / "basin.json", res)
    atomic_write_text(out / "summary.txt", summary_text(res) + "\n")
    print(summary_text(res))
    print(f"wrote {out}/basin.json and {len(figs)} figures in {timings['total_s']:.1f} s")
    return res


def _g(x: float | None) -> str:
    """3 significant digits; None (how the JSON stores inf: an episode that ended) as inf."""
    return "inf" if x is None else f"{x:.3g}"


def summary_text(res: dict[str, Any]) -> str:
    lines = ["starts (holds: no violation, Az <= 2 x Az(y0 = 0)):"]
    for scn, d in res["starts"].items():
        for c, sw in d.items():
            lines.append(f"  {scn:9s} {c:6s} holds {sw['n_holds']:2d}/{sw['n_starts']}  "
                         f"violated {sw['n_violated']:2d}  Az(y0=0) {sw['Az_y0_0']:.2e}  "
                         f"worst Az/Az0 {_g(sw['worst_Az_over_y0_0'])}")
    lines.append("reference sweep on mismatch (holds: Az <= 3 x nominal):")
    for k, sw in res["reference_sweep"].items():
        lines.append(f"  {k:12s} holds {sw['n_holds']:2d}/{sw['n']}  nominal Az {sw['Az_nominal']:.2e}  "
                     f"worst Az/nominal {_g(sw['worst_Az_over_nominal'])}")
    lines.append("long episodes (worst 10 s window over the 2-10 s mean |e|; regime left at):")
    for scn, d in res["long"].items():
        for lab, r in d.items():
            lines.append(f"  {scn:9s} {lab:28s} {r['duration_s']:5.0f} s  "
                         f"worst {_g(r['worst_window_over_2_10_s'])}  left at {r['regime_left_at_s']}")
    lines.append("open choices of the paper's C1 (holds over the starts; reproduction):")
    for lab, e in res["choices"].items():
        rp = e["reproduction"]
        lines.append(f"  {lab:22s} "
                     + "  ".join(f"{s} {e[s]['n_holds']}/{e[s]['n_starts']}" for s in START_SCENARIOS)
                     + f"  Ex1 Mz {rp['example1_C1_Mz']:.3g} Az {rp['example1_C1_Az']:.3g}  "
                     f"Ex2 max|e(tP)| {rp['example2_max_abs_e_tP']:.3g} viol {rp['example2_violations']}")
    lines.append("C1-AW ablation (holds over the starts):")
    for lab, e in res["aw_ablation"].items():
        lines.append(f"  {lab:22s} example2 {e['example2']['n_holds']}/{e['example2']['n_starts']}  "
                     f"example3 {e['example3']['n_holds']}/{e['example3']['n_starts']}  "
                     f"mismatch {e['mismatch']['n_holds']}/{e['mismatch']['n_starts']}  "
                     f"sweep {e['reference_sweep_1ms']['n_holds']}/{e['reference_sweep_1ms']['n']}  "
                     f"Az0 {e['example3']['Az_y0_0']:.2e} / {e['mismatch']['Az_y0_0']:.2e}"
                     + "".join(f"  long {s} worst {_g(r['worst_window_over_2_10_s'])}"
                               for s, r in e.get("long", {}).items())
                     + (f"  envelope-v0 failures {e['envelope-v0']['failure_rate']:.3f} median Az "
                        f"{e['envelope-v0']['median_Az']:.2e}" if "envelope-v0" in e else ""))
    if "suites" in res:
        for suite in ("envelope-v0", "envelope-ood-v0"):
            for c, agg in res["suites"][suite].items():
                lines.append(f"  {suite:16s} {c:6s} failure_rate {agg['failure_rate']:.3f}  "
                             f"median Az {agg['median_Az']:.2e}  cvar10 {agg['cvar10_Az']:.2e}")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
