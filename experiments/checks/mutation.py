"""Targeted mutation check: can the test suite fail on a plausible defect?

Each mutant is one small, plausible change (a sign, a term, a swapped index, a missing guard) to a
module that holds formulas or guarantees: hydro_env's dynamics, core, constraint, reward, normal_form,
and agents' c1, c2, pid, barrier_transform, residual. For each mutant the script copies the committed
tree (``git archive HEAD``, or the working tree with ``--worktree``) into a temporary folder once,
applies the mutant there (never to the working tree), runs only the test files that cover it, with
``HYDROSERVO_DISABLE_JIT=1`` (plain Python: no numba recompilation per mutant), and restores the file.

A mutant is *killed* when a test fails, *survived* when all pass, *timeout* when they run past the
limit, *stale* when its source snippet is no longer in the file (the code moved on: update the table),
*invalid* when the mutated file does not compile.
Mutants marked ``equivalent`` cannot change any observable result; the reason is given beside them and
they do not count in the score. Before the mutants, the selected tests run on the unmutated copy: they
must pass, or the check stops.

    python -m experiments.checks.mutation --out results/mutation.json            # all mutants, ~15 min
    python -m experiments.checks.mutation --only c1 residual --jobs 2            # a subset, two at a time

This is an experiment, not a CI step (docs/testing.md has the last result).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import platform
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from agents.cli_args import out_file_arg
from hydro_env.atomic import atomic_write_text

ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class Mutant:
    """One mutant: in ``path``, each ``old`` snippet (exactly once in the file) becomes ``new``."""

    name: str
    path: str
    edits: tuple[tuple[str, str], ...]
    tests: tuple[str, ...]
    what: str
    equivalent: str = ""  # why no observable result can change, for a mutant that cannot be killed


def M(name: str, path: str, old: str, new: str, tests: tuple[str, ...], what: str,
      equivalent: str = "") -> Mutant:
    return Mutant(name, path, ((old, new),), tests, what, equivalent)


DYN = ("tests/test_dynamics.py", "tests/test_normal_form.py")
ENV_END = ("tests/test_guarantees.py::test_termination_follows_the_true_position_not_the_measured_one",
           "tests/test_guarantees.py::test_numerical_failure_ends_the_episode_as_numerical",
           "tests/test_env.py::test_termination_on_constraint",
           "tests/test_env.py::test_reward_zero_for_zero_error_negative_otherwise",
           "tests/test_bounds_reference.py::test_margin")
BAR = ("tests/test_barrier_transform.py", "tests/test_c1.py")
C1T = ("tests/test_c1.py",)
C2T = ("tests/test_laws_by_hand.py::test_c2_kernel_equals_the_laws_by_hand",)
PIDT = ("tests/test_laws_by_hand.py::test_pid_is_the_textbook_law",)
RES = tuple(f"tests/test_residual.py::{t}" for t in (  # the likely killers first (-x stops there)
    "test_reference_stays_inside_the_band_over_whole_episodes", "test_reference_filter_is_critically_damped",
    "test_c1_tracks_the_shaped_reference_as_closely_as_yd", "test_voltage_authority_is_scaled_to_c1s_command",
    "test_untrained_deterministic_agent_reproduces_c1_exactly"))
FLOOR = ("tests/test_guarantees.py::test_finite_command_pushing_the_right_way_with_a_chamber_at_pr_or_ps",
         "tests/test_c1.py", "tests/test_laws_by_hand.py")

D, NF, CORE = "hydro_env/dynamics.py", "hydro_env/normal_form.py", "hydro_env/core.py"
C1, C2, PID, BT, RS = "agents/c1.py", "agents/c2.py", "agents/pid.py", "agents/barrier_transform.py", \
    "agents/residual.py"

MUTANTS: tuple[Mutant, ...] = (
    # --- the plant (eqs. 1-8)
    M("dyn-roots-swap", D, "return math.sqrt(max(ps - p1, 0.0)), math.sqrt(max(p2 - pr, 0.0))",
      "return math.sqrt(max(ps - p2, 0.0)), math.sqrt(max(p1 - pr, 0.0))", DYN,
      "u >= 0 orifice roots swapped"),
    M("dyn-roots-neg", D, "return math.sqrt(max(p1 - pr, 0.0)), math.sqrt(max(ps - p2, 0.0))",
      "return math.sqrt(max(ps - p1, 0.0)), math.sqrt(max(ps - p2, 0.0))", DYN,
      "u < 0 roots use the u >= 0 drop"),
    M("dyn-force-sign", D, "- ff + d1) / p[P_M]", "- ff - d1) / p[P_M]", DYN, "force disturbance sign"),
    M("dyn-damping-sign", D, "dv = (a * pl - p[P_B] * b_rel * v", "dv = (a * pl + p[P_B] * b_rel * v", DYN,
      "viscous damping sign"),
    M("dyn-leak1", D, "((-a * v - ct * pl + q1)", "((-a * v + ct * pl + q1)", DYN, "leakage sign in dP1"),
    M("dyn-q2", D, "(a * v + ct * pl - q2)", "(a * v + ct * pl + q2)", DYN,
      "flow disturbance q2 sign in dP2"),
    M("dyn-vol1", D, "v1 = p[P_V01] + a * y", "v1 = p[P_V01] - a * y", DYN, "chamber 1 volume"),
    M("dyn-bulk", D, "be = p[P_BE] * be_rel", "be = p[P_BE]", DYN, "bulk modulus disturbance dropped"),
    M("dyn-clamp-read", D, "    p1 = min(max(p1, pr), ps)\n", "", DYN, "pressure not clamped where read"),
    M("dyn-project", D, "    p1 = min(max(p1, p[P_PR]), p[P_PS])\n", "", DYN,
      "no projection of P1 after a sub-step"),
    M("dyn-endstop", D, "        v = min(v, 0.0)\n", "", DYN, "upper end stop not inelastic"),
    M("dyn-rk4-weight", D, "ny = y + h6 * (k10 + 2.0 * k20 + 2.0 * k30 + k40)",
      "ny = y + h6 * (k10 + 2.0 * k20 + k30 + 2.0 * k40)", ("tests/test_integrator.py",) + DYN,
      "an RK4 weight"),
    M("dyn-friction", D, "level = fc + (fs - fc) * math.exp(-r * r)",
      "level = fs + (fs - fc) * math.exp(-r * r)",
      DYN, "Stribeck level"),
    M("dyn-valve", D, "du = 2.0 * math.pi * p[P_VALVE_HZ] * (u_cmd - uv)",
      "du = math.pi * p[P_VALVE_HZ] * (u_cmd - uv)",
      DYN, "valve bandwidth in rad/s"),
    M("nf-g3-volume", NF, "(max(r1, rmin) / v1 + max(r2, rmin) / v2)",
      "(max(r1, rmin) / v1 + max(r2, rmin) / v1)", DYN + C1T, "g3 divides R2 by V1"),
    M("nf-xi3", NF, "(1.0 / v1 + 1.0 / v2) * v", "(1.0 / v1 - 1.0 / v2) * v", DYN + C1T, "xi3 volume sum"),
    M("nf-floor", NF, "rmin = min_drop ** 0.5", "rmin = min_drop", FLOOR + DYN,
      "g3 floor on R, not on the drop"),
    # --- termination, margin, reward
    M("core-measured-y", CORE, "margin = bound_margin(x[X_Y], meas[M_F1], meas[M_F2])",
      "margin = bound_margin(meas[0], meas[M_F1], meas[M_F2])", ENV_END, "termination on the measured y"),
    M("core-error-measured", CORE, "err = x[X_Y] - meas[M_YD]", "err = meas[0] - meas[M_YD]",
      ENV_END + ("tests/test_policy.py",), "reward/error on the measured y"),
    M("core-numerical", CORE, "    if status != STATUS_OK:\n        return status\n    if margin",
      "    if margin", ENV_END, "a numerical failure reported as a constraint or not at all"),
    M("core-margin-strict", CORE, "if margin <= 0.0:", "if margin < 0.0:", ENV_END, "y exactly on the bound",
      equivalent="margin == 0.0 exactly needs y == F(t) to the last bit, a set of measure zero"),
    M("constraint-sign", "hydro_env/constraint.py", "return min(y + f1, f2 - y)",
      "return min(y + f1, f2 + y)", ENV_END, "upper margin sign"),
    M("reward-abs", "hydro_env/reward.py", "-math.log1p(abs(error) / error_scale)",
      "-math.log1p(error / error_scale)", ENV_END, "reward of a signed error"),
    # --- conversion function (eqs. 9-10)
    M("bt-mu2-sign", BT, "mu2 = -y * (df1 * f2", "mu2 = y * (df1 * f2", BAR, "mu2 sign"),
    M("bt-mu2-term", BT, "(df2 - df1) * y)", "(df2 + df1) * y)", BAR, "mu2 bracket"),
    M("bt-mu1", BT, "mu1 = (f1 * f2 + y * y) / den", "mu1 = (f1 * f2 - y * y) / den", BAR, "mu1 numerator"),
    M("bt-clamp", BT, "return min(max(y, -f1 + d), f2 - d)", "return min(max(y, -f1 - d), f2 - d)", BAR,
      "clamp lets y reach -F1"),
    # --- C1 (section 3.3)
    M("c1-alpha2-cross", C1, "- mu1 * v1 - mu1 * i1 - chi2", "+ mu1 * v1 - mu1 * i1 - chi2", C1T,
      "alpha2's cross term - mu1 v1 (issue 17)"),
    M("c1-alpha2-iota", C1, "- mu1 * v1 - mu1 * i1 - chi2", "- mu1 * v1 + mu1 * i1 - chi2", C1T,
      "alpha2's - mu1 iota1"),
    M("c1-alpha1-mu2", C1, "- mu1 * nu1 - mu2) / mu1", "- mu1 * nu1 + mu2) / mu1", C1T, "alpha1's mu2"),
    M("c1-alpha1-kap", C1, "dalpha0 - kap1 * p * i1", "dalpha0 + kap1 * p * i1", C1T, "alpha1's kap1 term"),
    M("c1-u-v2", C1, "- v2 - i2 - chi3", "+ v2 - i2 - chi3", C1T, "u's - v2"),
    M("c1-u-xi3", C1, "+ xi3_of(y, x2, nom)", "- xi3_of(y, x2, nom)", C1T, "u's xi3"),
    M("c1-iota1", C1, "mu1 * (i2 + eps2) - mu1 * nu1", "mu1 * (i2 - eps2) - mu1 * nu1", C1T, "diota1's eps2"),
    M("c1-iota2", C1, "(i3 + eps3) - mu1 * i1 - nu2", "(i3 + eps3) + mu1 * i1 - nu2", C1T,
      "diota2's mu1 iota1"),
    M("c1-iota3", C1, "exp_step(i3, kap3 * p, -i2", "exp_step(i3, kap3 * p, i2", C1T, "diota3's sign"),
    M("c1-nu", C1, "return iota * n_hat * n_hat / (", "return iota * n_hat / (", C1T, "nu's N^2"),
    M("c1-nu1-w", C1, "_nu(i1, n1, w_t / mu1)", "_nu(i1, n1, w_t * mu1)", C1T, "nu1's w1 / mu1"),
    M("c1-varpi", C1, "varpi = s * fnorm * fnorm /", "varpi = s * fnorm /", C1T, "varpi's |f|^2"),
    M("c1-chi", C1, "chi = sv * varpi * m_hat * m_hat /", "chi = sv * m_hat * m_hat /", C1T, "chi's varpi^2"),
    M("c1-dM2", C1, "k[K_GAM2] * p * varpi2 * s2", "k[K_GAM2] * varpi2 * s2", C1T, "dM2's p"),
    M("c1-dN1", C1, "k[K_G11] * p * p * mu1 * abs(i1)", "k[K_G11] * p * mu1 * abs(i1)", C1T, "dN1's p^2"),
    M("c1-filter-exp", C1, "k[K_W2] * pk, dt)", "k[K_W2] * p, dt)", C1T, "filter 2 ignores the exponent"),
    M("c1-wt", C1, "k[K_WNUM] / (1.0 + t)", "k[K_WNUM] / (2.0 + t)", C1T, "w(t)"),
    M("c1-floor", C1, "nom, min_drop)\n    u = num / g3", "nom, 0.0)\n    u = num / g3", FLOOR,
      "no g3 floor"),
    # --- C2 (ref. [33], our reading)
    M("c2-gbar1", C2, "gbar1 = -z1 *", "gbar1 = z1 *", C2T, "gbar1 sign",
      equivalent="gbar1 enters C2 only through tau1 = gbar1^2"),
    M("c2-eta1", C2, "eta1 = (fl * fu + z1 * z1)", "eta1 = (fl * fu - z1 * z1)", C2T, "eta1 numerator"),
    M("c2-alpha2", C2, "+ eta1 * eta1 * s1 * s1)", "- eta1 * eta1 * s1 * s1)", C2T, "alpha2's coupling term"),
    M("c2-u-z2", C2, "+ z2 * z2)", "- z2 * z2)", C2T, "u's z2^2"),
    M("c2-dfu", C2, "dfu = meas[M_DF2] - dyd", "dfu = meas[M_DF2] + dyd", C2T, "dFu"),
    M("c2-p1", C2, "p1 = min(math.exp(k[Q_BETA] * t), k[Q_P1MAX])", "p1 = math.exp(k[Q_BETA] * t)", C2T,
      "p1 not capped"),
    # --- PID
    M("pid-error", PID, "e = meas[M_YD] - meas[M_Y]", "e = meas[M_Y] - meas[M_YD]", PIDT, "error sign"),
    M("pid-integral", PID, "st[PS_INT] += e * dt", "st[PS_INT] += e", PIDT, "integral without dt"),
    M("pid-rate", PID, "de = meas[M_DYD] - meas[M_V]", "de = meas[M_DYD] + meas[M_V]", PIDT, "rate sign"),
    # --- residual wrapper (reference channel, voltage channel)
    M("res-lower", RS, "lo = -f1 + m - yd", "lo = -f1 - m - yd", RES, "lower margin sign (issue 17)"),
    M("res-upper", RS, "hi = f2 - m - yd", "hi = f2 + m - yd", RES, "upper margin sign (issue 17)"),
    M("res-clip", RS, "target = min(max(a * ref_amp, lo), hi)", "target = a * ref_amp", RES,
      "no clip of the target (issue 17)"),
    Mutant("res-no-projection", RS, (("if d < lo:", "if False:"), ("elif d > hi:", "elif False:")), RES,
           "the filter state not projected (the lag defect of issue 17)"),
    M("res-edge-rate", RS, "dd = max(dd, -meas[M_DF1] + dm - meas[M_DYD])", "dd = max(dd, 0.0)", RES,
      "the lower edge's rate ignored"),
    M("res-edge-rate-upper", RS, "dd = min(dd, meas[M_DF2] - dm - meas[M_DYD])", "dd = min(dd, 0.0)", RES,
      "the upper edge's rate ignored"),
    M("res-filter", RS, "- 2.0 * w * dd", "- w * dd", RES, "filter not critically damped"),
    M("res-rate-hidden", RS, "shaped[M_DYD] += dd\n", "shaped[M_DYD] += 0.0\n", RES,
      "C1 not given the correction's rate"),
    M("res-voltage", RS, "u_req = u_base + (a * authority if", "u_req = u_base + (0.5 * a * authority if",
      RES,
      "voltage authority halved"),
)


def copy_tree(dest: Path, worktree: bool) -> str:
    """The committed tree (or the working tree's tracked and untracked, non-ignored files) into dest;
    returns the commit it came from."""
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                            check=True).stdout.strip()
    if worktree:
        names = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT,
                               capture_output=True, check=True).stdout.decode().split("\0")
        for n in filter(None, names):
            src = ROOT / n
            if src.is_file():
                (dest / n).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, dest / n)
        return commit + "+worktree"
    data = subprocess.run(["git", "archive", "HEAD"], cwd=ROOT, capture_output=True, check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(dest, filter="data")
    return commit


def run_tests(tree: Path, tests: tuple[str, ...], timeout: float) -> tuple[str, float, str]:
    """('passed' | 'failed' | 'timeout', seconds, the first failing test's line)."""
    env = dict(os.environ, HYDROSERVO_DISABLE_JIT="1", PYTHONDONTWRITEBYTECODE="1")
    cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", "--no-header", *tests]
    t0 = time.perf_counter()
    try:
        r = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - t0, ""
    dt = time.perf_counter() - t0
    failed = [ln for ln in r.stdout.splitlines() if ln.startswith(("FAILED", "ERROR", "E   "))]
    if r.returncode == 0:
        return "passed", dt, ""
    last = r.stdout.strip().splitlines()[-1:] or [""]
    return "failed", dt, (failed[0] if failed else last[0])[:300]


def run_mutant(mu: Mutant, tree: Path, timeout: float) -> dict:
    src = tree / mu.path
    text = src.read_text()
    row = {"name": mu.name, "module": mu.path, "what": mu.what, "tests": list(mu.tests)}
    if mu.equivalent:
        row["equivalent"] = mu.equivalent
    mutated = text
    for old, new in mu.edits:
        if mutated.count(old) != 1:
            return row | {"status": "stale", "seconds": 0.0,
                          "detail": f"snippet found {mutated.count(old)} times: {old[:60]!r}"}
        mutated = mutated.replace(old, new)
    try:
        compile(mutated, str(src), "exec")
    except SyntaxError as e:  # a broken mutant is no test of the tests
        return row | {"status": "invalid", "seconds": 0.0, "detail": f"does not compile: {e}"}
    src.write_text(mutated)
    try:
        result, seconds, detail = run_tests(tree, mu.tests, timeout)
    finally:
        src.write_text(text)
    status = {"failed": "killed", "passed": "survived", "timeout": "timeout"}[result]
    return row | {"status": status, "seconds": round(seconds, 1), "detail": detail}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=out_file_arg, default="results/mutation.json",
                    help="result file (JSON; checked before the mutants run, written atomically)")
    ap.add_argument("--only", nargs="*", default=None,
                    help="run the mutants whose name starts with one of these prefixes")
    ap.add_argument("--jobs", type=int, default=1, help="mutants run at once, each in its own copy")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per mutant's test run")
    ap.add_argument("--worktree", action="store_true",
                    help="mutate a copy of the working tree (uncommitted changes included), not HEAD")
    ap.add_argument("--check", action="store_true",
                    help="only check that every mutant's snippet is found once in the tree")
    a = ap.parse_args(argv)
    if a.check:
        bad = [(m.name, old[:50]) for m in MUTANTS for old, _ in m.edits
               if (ROOT / m.path).read_text().count(old) != 1]
        print(f"{len(MUTANTS)} mutants, {len(bad)} stale in the working tree: {bad}")
        return {"stale": bad}
    if a.jobs < 1:
        raise SystemExit(f"--jobs = {a.jobs} must be at least 1")
    chosen = [m for m in MUTANTS if a.only is None or m.name.startswith(tuple(a.only))]
    if not chosen:
        raise SystemExit(f"--only {a.only}: no mutant matches; names: {[m.name for m in MUTANTS]}")
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="hydroservo-mutation-") as tmp:
        trees = [Path(tmp) / f"tree{i}" for i in range(min(a.jobs, len(chosen)))]
        for tree in trees:
            tree.mkdir()
            source = copy_tree(tree, a.worktree)
        tests = tuple(dict.fromkeys(t for m in chosen for t in m.tests))
        base, base_s, detail = run_tests(trees[0], tests, a.timeout * 2)
        print(f"baseline (unmutated, {len(tests)} test selections): {base} in {base_s:.0f} s", flush=True)
        if base != "passed":
            raise SystemExit(f"the selected tests do not pass on the unmutated copy: {detail}")
        rows: list[dict] = []

        def work(i: int) -> dict:
            return run_mutant(chosen[i], trees[i % len(trees)], a.timeout)

        if a.jobs == 1:
            for i in range(len(chosen)):
                rows.append(work(i))
                r = rows[-1]
                print(f"{r['status']:9s} {r['name']:22s} {r['seconds']:6.1f} s  {r['what']}", flush=True)
        else:  # mutant i runs in tree i mod jobs; one mutant per tree at a time
            groups = [[i for i in range(len(chosen)) if i % len(trees) == j] for j in range(len(trees))]
            with ThreadPoolExecutor(len(trees)) as pool:
                for part in pool.map(lambda g: [work(i) for i in g], groups):
                    rows.extend(part)
            rows.sort(key=lambda r: [m.name for m in chosen].index(r["name"]))
            for r in rows:
                print(f"{r['status']:9s} {r['name']:22s} {r['seconds']:6.1f} s  {r['what']}", flush=True)
    counted = [r for r in rows if r["status"] not in ("stale", "invalid") and not r.get("equivalent")]
    killed = sum(r["status"] == "killed" for r in counted)
    summary = {
        "score": round(killed / len(counted), 4) if counted else None,
        "killed": killed, "counted": len(counted),
        "survived": [r["name"] for r in counted if r["status"] == "survived"],
        "timeout": [r["name"] for r in counted if r["status"] == "timeout"],
        "equivalent": [r["name"] for r in rows if r.get("equivalent")],
        "stale": [r["name"] for r in rows if r["status"] == "stale"],
        "invalid": [r["name"] for r in rows if r["status"] == "invalid"],
        "source": source, "jit": "disabled (HYDROSERVO_DISABLE_JIT=1)",
        "command": "python -m experiments.checks.mutation "
                   + " ".join(argv if argv is not None else sys.argv[1:]),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}",
        "baseline_s": round(base_s, 1), "total_s": round(time.perf_counter() - t_start, 1),
        "mutants": rows,
    }
    out = Path(a.out)
    atomic_write_text(out, json.dumps(summary, indent=2) + "\n")  # complete or absent
    print(f"score {killed}/{len(counted)} = {summary['score']}; survived {summary['survived']}; "
          f"equivalent {summary['equivalent']}; stale {summary['stale']} -> {out}")
    return summary


if __name__ == "__main__":
    main()
