"""Reproduce the paper's Examples 1-3 on the environment's simulation core.

    python -m experiments.reproduce_paper --out DIR

writes DIR/summary.json (the shape fixed by the project), DIR/table2.md (our indices beside the
paper's), DIR/variants.json (the runs that explain where and why the paper does not reproduce as
written: the paper's x1(0) = 1 m, C1 at a 1 ms control period, the example listing's filter
exponent, literal readings of C2, Example 2's infeasible starts; each failing run also from eight
starts displaced by 1e-12 to 1e-9 m, since a run that winds up is chaotic) and PNG analogues of
Figs. 2-14. Deterministic: Example 3's noise comes from seed 0 (the generator HydroServo-v0 uses).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.barrier_transform import zeta_mu
from agents.c1 import (
    S_ALPHA1,
    S_ALPHA2,
    S_EPS2,
    S_EPS3,
    S_I1,
    S_I2,
    S_I3,
    S_M2,
    S_M3,
    S_N1,
    S_N2,
)
from agents.cli_args import OutPathError, check_out_dir
from agents.controller import make_controller
from agents.figures import save_figure
from agents.output_folder import OutputFolderError, claim_folder
from agents.rollout import L_E, L_F1, L_F2, L_P1, L_P2, L_T, L_U, L_Y, L_YD, Trajectory, rollout
from hydro_env.atomic import atomic_write_json, atomic_write_text
from hydro_env.metrics import tracking_indices
from hydro_env.scenario import Scenario
from hydro_env.scenarios import make_scenario
from hydro_env.termination import status_name

PAPER_TABLE2 = {"C1": (0.0008, 0.0003), "C2": (0.0237, 0.0158), "C3": (0.0871, 0.0275),
                "C4": (0.0874, 0.0293), "C5": (0.1750, 0.0575)}
EXAMPLE2_STARTS = (-0.45, -0.3, -0.15, 0.0, 0.1, 0.25, 0.4, 0.55)
EXAMPLE2_INFEASIBLE = (-0.6, 0.7)
EXAMPLE3_SEED = 0
# starts displaced by these few nm to pm: a failing run that winds up is chaotic, and whether it
# leaves the bounds or stays in them with Mz ~ 1 m changes with the last bits of the arithmetic
PERTURBATIONS_M = (-1e-9, -1e-10, -1e-11, -1e-12, 1e-12, 1e-11, 1e-10, 1e-9)


def _indices(tr: Trajectory, sc: Scenario) -> dict[str, Any]:
    complete = tr.n_steps == int(round(sc.duration / sc.control_period))
    out: dict[str, Any] = {"Mz": None, "Az": None, "Sz": None}
    if complete:
        ind = tracking_indices(tr[L_T], tr[L_E], sc.steady_window)
        out = {k: ind[k] for k in ("Mz", "Az", "Sz")}
    out["violated"] = bool(tr.violated)
    if not complete:
        out["ended_at_s"] = float(tr[L_T][-1])
        out["status"] = status_name(tr.status)
    return out


def _error_at(tr: Trajectory, t: float) -> float | None:
    k = int(round(t / (tr[L_T][1] - tr[L_T][0])))
    return float(tr[L_E][k]) if k <= tr.n_steps else None


# ------------------------------------------------------------------------------------- examples
def example1() -> tuple[dict[str, Any], dict[str, Trajectory], Scenario]:
    sc = make_scenario("example1")
    runs = {name: rollout(make_controller(name, sc), sc) for name in ("C1", "C2", "C3", "C4", "C5")}
    res: dict[str, Any] = {"window_s": list(sc.steady_window)}
    res.update({name: _indices(tr, sc) for name, tr in runs.items()})
    return res, runs, sc


def example2() -> tuple[dict[str, Any], dict[float, Trajectory], Scenario]:
    sc = make_scenario("example2")
    c1 = make_controller("C1", sc)
    t_p = c1.config.t_p  # type: ignore[union-attr]
    runs = {y0: rollout(c1, sc, y0=y0) for y0 in EXAMPLE2_STARTS}
    out = []
    for y0, tr in runs.items():
        ind = _indices(tr, sc)
        out.append({"x0_m": y0, "e_at_tP_m": _error_at(tr, t_p), "Mz": ind["Mz"],
                    "violated": ind["violated"]})
    return {"tP_s": t_p, "runs": out}, runs, sc


def example3() -> tuple[dict[str, Any], dict[str, Trajectory], Scenario]:
    sc = make_scenario("example3")
    # C1-AW (beyond the paper, docs/c1-envelope.md) runs beside them for table2.md's Example 3 rows;
    # summary.json keeps its agreed shape (C1 and PID)
    runs = {name: rollout(make_controller(name, sc), sc, seed=EXAMPLE3_SEED)
            for name in ("C1", "PID", "C1-AW")}
    res: dict[str, Any] = {"window_s": list(sc.steady_window)}
    res.update({name: _indices(runs[name], sc) for name in ("C1", "PID")})
    return res, runs, sc


def _perturbed(name: str, sc: Scenario, y0: float, **gains: Any) -> dict[str, Any]:
    """Controller `name` on sc from y0 + d for each d in PERTURBATIONS_M: which runs end early
    (and when) and the Mz of those that complete."""
    ended, mz = [], []
    for d in PERTURBATIONS_M:
        ind = _indices(rollout(make_controller(name, sc, **gains), sc, y0=y0 + d), sc)
        if ind["Mz"] is None:
            ended.append(ind["ended_at_s"])
        else:
            mz.append(ind["Mz"])
    return {"perturbations_m": list(PERTURBATIONS_M), "n_runs": len(PERTURBATIONS_M),
            "n_ended_early": len(ended), "ended_at_s": ended, "Mz_of_completed_m": mz}


def variants() -> dict[str, Any]:
    """Runs beside the table that say where the paper does not reproduce as written, and why."""
    out: dict[str, Any] = {}
    # The paper's start x1(0) = 1 m, 0.1 m below F2(0) = 1.1 m.
    sc = make_scenario("example1_paper_start")
    p = sc.plant
    _, mu1, _ = zeta_mu(sc.y0, *sc.bounds(0.0))
    start: dict[str, Any] = {"x0_m": sc.y0, "F2_0_m": sc.bounds(0.0)[2], "mu1_0": mu1,
                             "max_acceleration_m_s2": p.max_acceleration}
    for name in ("C1", "C3"):
        c = make_controller(name, sc)
        tr = rollout(c, sc)
        first = tr.diag[0]
        start[name] = {**_indices(tr, sc),
                       "alpha1_0_m_s": float(first[S_ALPHA1]),
                       "alpha2_0_m_s2": float(first[S_ALPHA2]),
                       "share_of_time_at_pressure_limits": float(np.mean(
                           (tr[L_P1] <= p.return_pressure + 1.0) | (tr[L_P1] >= p.supply_pressure - 1.0)
                           | (tr[L_P2] <= p.return_pressure + 1.0) | (tr[L_P2] >= p.supply_pressure - 1.0))),
                       "perturbed_starts": _perturbed(name, sc, sc.y0)}
    out["example1_paper_start"] = start
    # C1 at the environment's 1 ms control period, and with the example listing's k = 2.
    for label, sc_kw, c_kw in (("C1_1ms", {"control_period": 1e-3}, {}),
                               ("C1_filter_k2", {}, {"filter_exponent": 2.0}),
                               ("C1_filter_k2_1ms", {"control_period": 1e-3}, {"filter_exponent": 2.0})):
        s = make_scenario("example1", **sc_kw)
        tr = rollout(make_controller("C1", s, **c_kw), s)
        out[f"example1_{label}"] = {**_indices(tr, s), "mean_abs_u_V": float(np.mean(np.abs(tr[L_U]))),
                                    "M3_end": float(tr.diag[tr.n_steps, S_M3])}
        if sc_kw:  # the failing 1 ms runs
            out[f"example1_{label}"]["perturbed_starts"] = _perturbed("C1", s, s.y0, **c_kw)
    # C2: the literal reading and each of the two choices alone.
    s = make_scenario("example1")
    for label, kw in (("C2_literal", {"scale_by_g3": False, "filter_exponent": 0.0}),
                      ("C2_fixed_filters", {"filter_exponent": 0.0}),
                      ("C2_filters_w_p1", {"filter_exponent": 1.0}),
                      ("C2_without_g3", {"scale_by_g3": False})):
        tr = rollout(make_controller("C2", s, **kw), s)
        out[f"example1_{label}"] = {**_indices(tr, s), "mean_abs_u_V": float(np.mean(np.abs(tr[L_U])))}
        if tr.violated:
            out[f"example1_{label}"]["perturbed_starts"] = _perturbed("C2", s, s.y0, **kw)
    # Example 2 starts next to a bound.
    s2 = make_scenario("example2")
    c1 = make_controller("C1", s2)
    out["example2_infeasible_starts"] = [
        {"x0_m": y0, **_indices(tr, s2), "e_at_tP_m": _error_at(tr, 1.0),
         "perturbed_starts": _perturbed("C1", s2, y0)}
        for y0, tr in ((y0, rollout(c1, s2, y0=y0)) for y0 in EXAMPLE2_INFEASIBLE)]
    # Example 3 without noise (the env-policy check uses this) and C1 at 0.1 ms.
    s3 = make_scenario("example3", sigma_y=0.0, sigma_v=0.0, sigma_p1=0.0, sigma_p2=0.0)
    out["example3_noise_free_C1"] = _indices(rollout(make_controller("C1", s3), s3), s3)
    # the filter exponent under Example 3's noise: k = 2 passes the noise into the command
    s3n = make_scenario("example3")
    for label, kw in (("C1", {}), ("C1_filter_k2", {"filter_exponent": 2.0})):
        tr = rollout(make_controller("C1", s3n, **kw), s3n, seed=EXAMPLE3_SEED)
        out[f"example3_{label}_command"] = {**_indices(tr, s3n),
                                            "mean_abs_u_V": float(np.mean(np.abs(tr[L_U]))),
                                            "share_saturated": float(np.mean(np.abs(tr[L_U]) >= 10.0))}
    return out


# ------------------------------------------------------------------------------------- figures
def figures(out: Path, ex1: dict[str, Trajectory], ex2: dict[float, Trajectory],
            ex3: dict[str, Trajectory], sc3: Scenario) -> list[str]:
    names: list[str] = []

    def fig(name: str, title: str, ylabel: str, series: list[tuple[np.ndarray, np.ndarray, str]],
            logy: bool = False) -> None:
        def draw(ax: Any) -> None:
            for t, y, lab in series:
                ax.plot(t, y, label=lab, lw=1.0)

        names.append(save_figure(out / f"{name}.png", title, "t (s)", ylabel, draw, logy=logy))

    c1 = ex1["C1"]
    t = c1[L_T]
    fig("fig02_example1_tracking", "Example 1: tracking of C1 within the bounds", "position (m)",
        [(t, c1[L_Y], "y (C1)"), (t, c1[L_YD], "yd"), (t, -c1[L_F1], "-F1"), (t, c1[L_F2], "F2")])
    fig("fig03_example1_errors", "Example 1: tracking errors |e| of C1-C5", "|e| (m)",
        [(tr[L_T], np.abs(tr[L_E]) + 1e-12, n) for n, tr in ex1.items()], logy=True)
    d = c1.diag[: c1.n_steps + 1]
    fig("fig04_example1_filter_errors", "Example 1: filtering errors of C1", "eps",
        [(t, d[:, S_EPS2], "eps2"), (t, d[:, S_EPS3], "eps3")])
    fig("fig05_example1_auxiliary", "Example 1: auxiliary signals of C1", "iota",
        [(t, d[:, S_I1], "iota1"), (t, d[:, S_I2], "iota2"), (t, d[:, S_I3], "iota3")])
    fig("fig06_example1_M_estimates", "Example 1: estimates M2, M3 of C1", "M",
        [(t, d[:, S_M2], "M2"), (t, d[:, S_M3], "M3")])
    fig("fig07_example1_N_estimates", "Example 1: estimates N1, N2 of C1", "N",
        [(t, d[:, S_N1], "N1"), (t, d[:, S_N2], "N2")])
    fig("fig08_example1_input", "Example 1: control input of C1", "u (V)", [(t, c1[L_U], "u")])
    tr01 = ex2[0.1]
    fig("fig09_example2_tracking", "Example 2: tracking of C1, x1(0) = 0.1 m", "position (m)",
        [(tr01[L_T], tr01[L_Y], "y"), (tr01[L_T], tr01[L_YD], "yd"),
         (tr01[L_T], -tr01[L_F1], "-F1"), (tr01[L_T], tr01[L_F2], "F2")])
    fig("fig10_example2_errors", "Example 2: |e| for several x1(0) (tP = 1 s)", "|e| (m)",
        [(tr[L_T], np.abs(tr[L_E]) + 1e-12, f"x1(0) = {y0:+.2f}") for y0, tr in ex2.items()], logy=True)
    fig("fig11_example2_input", "Example 2: control input of C1, x1(0) = 0.1 m", "u (V)",
        [(tr01[L_T], tr01[L_U], "u")])
    c13 = ex3["C1"]
    from agents.rollout import env_normals

    nrm = env_normals(sc3, c13.n_steps, EXAMPLE3_SEED)
    fig("fig12_example3_noise", "Example 3: position measurement noise", "noise (m)",
        [(c13[L_T], nrm[: c13.n_steps + 1, 0] * sc3.noise.sigma_y, "y noise")])
    fig("fig13_example3_errors", "Example 3: |e| of C1 and PID (noise, +-10 V)", "|e| (m)",
        [(tr[L_T], np.abs(tr[L_E]) + 1e-12, n) for n, tr in ex3.items()], logy=True)
    fig("fig14_example3_input", "Example 3: control input of C1", "u (V)", [(c13[L_T], c13[L_U], "u")])
    return names


def table2(ex1: dict[str, Any], ex3: dict[str, Any], beyond: dict[str, Any] | None = None) -> str:
    lines = ["# Table 2 analogue: steady-state indices, Example 1 "
             f"(window {ex1['window_s'][0]:g}-{ex1['window_s'][1]:g} s)", "",
             "| controller | Mz (m) | Az (m) | Sz (m) | paper Mz (m) | paper Az (m) | C1's Mz below this |",
             "|---|---|---|---|---|---|---|"]
    mz1 = ex1["C1"]["Mz"]
    for name in ("C1", "C2", "C3", "C4", "C5"):
        r = ex1[name]
        pm, pa = PAPER_TABLE2[name]
        red = "" if name == "C1" or r["Mz"] is None or mz1 is None else f"{100 * (1 - mz1 / r['Mz']):.1f} %"
        fmt = lambda v: "-" if v is None else f"{v:.2e}"  # noqa: E731
        lines.append(f"| {name} | {fmt(r['Mz'])} | {fmt(r['Az'])} | {fmt(r['Sz'])} | {pm} | {pa} | {red} |")
    lines += ["", f"# Example 3 (window {ex3['window_s'][0]:g}-{ex3['window_s'][1]:g} s, noise seed "
              f"{EXAMPLE3_SEED})", "", "| controller | Mz (m) | Az (m) | Sz (m) |", "|---|---|---|---|"]
    for name in ("C1", "PID"):
        r = ex3[name]
        lines.append(f"| {name} | {r['Mz']:.2e} | {r['Az']:.2e} | {r['Sz']:.2e} |")
    for name, r in (beyond or {}).items():  # beyond the paper
        lines.append(f"| {name} (beyond the paper) | {r['Mz']:.2e} | {r['Az']:.2e} | {r['Sz']:.2e} |")
    return "\n".join(lines) + "\n"


PAPER_ENTRIES = ("summary.json", "table2.md", "variants.json", "*.png")  # a folder's before owner.json


def _out_arg(path: str) -> Path:
    """argparse ``type=`` for --out: checked at parse time, created only by the folder's claim."""
    try:
        return check_out_dir(path, option="", create=False)
    except OutPathError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, type=_out_arg,
                    help="output directory (checked, claimed and created before any work)")
    ap.add_argument("--overwrite", action="store_true",
                    help="delete the output of another configuration (or job) in --out first")
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    args = ap.parse_args(argv)
    out: Path = args.out
    try:  # the folder is this job's (owner.json) and locked while it writes, from the start
        claim = claim_folder(out, "reproduce_paper", {"figures": not args.no_figures},
                             overwrite=args.overwrite, legacy=PAPER_ENTRIES)
    except OutputFolderError as e:
        ap.error(str(e))
    with claim:
        return _reproduce(out, args.no_figures)


def _reproduce(out: Path, no_figures: bool) -> dict[str, Any]:
    t0 = time.perf_counter()
    r1, runs1, _ = example1()
    r2, runs2, _ = example2()
    r3, runs3, sc3 = example3()
    summary = {"example1": r1, "example2": r2, "example3": r3}
    atomic_write_json(out / "summary.json", summary)
    beyond = {"C1-AW": _indices(runs3["C1-AW"], sc3)}
    atomic_write_text(out / "table2.md", table2(r1, r3, beyond))
    atomic_write_json(out / "variants.json", variants())
    figs = [] if no_figures else figures(out, runs1, runs2, runs3, sc3)
    dt = time.perf_counter() - t0
    print(table2(r1, r3, beyond))
    e_tp = [abs(r["e_at_tP_m"]) for r in r2["runs"] if r["e_at_tP_m"] is not None]
    print(f"Example 2: |e(tP)| from {min(e_tp):.3e} to {max(e_tp):.3e} m over x1(0) = "
          f"{[r['x0_m'] for r in r2['runs']]}; violations: {[r['violated'] for r in r2['runs']]}")
    print(f"wrote {out}/summary.json, table2.md, variants.json and {len(figs)} figures in {dt:.1f} s")
    return summary


if __name__ == "__main__":
    main()
