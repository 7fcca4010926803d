"""Performance figures of HydroServo, measured in one run and written as one JSON file (atomically).

    python -m experiments.bench --out bench.json

Figures (targets in TARGETS):

- ``step_vs_pendulum``: median time of one ``env.step`` of HydroServo-v0 (through ``gym.make``) in
  the C1 residual setup with zero action, over the median time of one ``Pendulum-v1`` step (through
  ``gym.make``), same process, repeats interleaved. The residual setup is
  ``gym.make("HydroServoResidual-v0", scenario="example3", channel="voltage", agent_period=0.001)``
  (C1 and the residual every control period, so that one step is one HydroServo-v0 step; the
  10 ms agent period's cost per control period is reported too), else a loop
  ``u = C1(measurement); env.step([u / u_max])``.
- ``substeps_per_s``: plant RK4 sub-steps per second on one core in batch mode: a compiled loop of
  ``control_step`` over N plants x steps (example3, noise on), sub-steps = steps x n_sub x N.
- ``reproduce_paper_s``: wall time of ``python -m experiments.reproduce_paper --out <tmpdir>``.
- ``vs_solve_ivp``: wall time of the same closed loop (C1 on example3 without noise, 2 s, 1 ms
  zero-order hold) written with ``scipy.integrate.solve_ivp(method="RK45")`` per period and the
  controller called in Python between periods, over our compiled ``agents.rollout.rollout`` at the
  default 0.1 ms sub-step, with RK45 at the cheapest setting at least as accurate as ours (error
  against a DOP853 reference, rtol 1e-10). Settings are scanned in order of cost: rtol from 1e-3
  to 1e-9 (atol scaled by the states' magnitudes), then ``max_step`` = dt/2, dt/3, dt/4: RK45
  takes one step per period at every tolerance (the period bounds its step) and its error stalls
  at about 4 times ours, so it needs ``max_step`` to match. ``vs_solve_ivp_tolerances_only``: the
  same against the loosest tolerance within ``ERROR_MATCH`` of our error without ``max_step``
  (RK45 less accurate than ours; the rule of earlier versions). ``vs_solve_ivp_substep_1ms``: our
  RK4 at one sub-step per period against that cheapest RK45 setting (both errors reported).
  Repeats are interleaved so that a change of load hits all alike; figures are ratios of medians
  (``vs_solve_ivp_from_min``: of the minima).
- ``period_us``: where a closed-loop period goes: the integration alone, and the rollout with the
  PID and with C1 (us per period, minimum over repeats).
- ``sac_env_fraction``: share of Stable-Baselines3 SAC training wall time (MlpPolicy [64, 64],
  learning_starts 200, train_freq 1, 2000 timesteps, one torch thread) spent inside ``env.step``.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import hydro_env  # noqa: F401  (registers HydroServo-v0)
from agents.controller import make_controller
from agents.rollout import L_P1, L_P2, L_U, L_V, L_Y, rollout
from hydro_env.atomic import atomic_write_json
from hydro_env.core import CoreArrays, control_step, new_work, observe
from hydro_env.dynamics import STATUS_OK, advance_period, plant_rhs
from hydro_env.jit import njit
from hydro_env.scenarios import make_scenario

TARGETS = {"step_vs_pendulum": ("<=", 1.5), "substeps_per_s": (">=", 2e6),
           "reproduce_paper_s": ("<=", 20.0), "vs_solve_ivp": (">=", 100.0),
           "sac_env_fraction": ("<=", 0.1)}
REPO = Path(__file__).resolve().parent.parent
ERROR_MATCH = 10.0
RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
NOISE_OFF = {"sigma_y": 0.0, "sigma_v": 0.0, "sigma_p1": 0.0, "sigma_p2": 0.0}


def _median(xs: list[float]) -> float:
    return float(statistics.median(xs))


# --------------------------------------------------------------------------- step_vs_pendulum
def _per_step(env: gym.Env, step: Callable[[], Any], n: int, seed: int = 0) -> float:
    env.reset(seed=seed)
    t0 = time.perf_counter()
    for _ in range(n):
        step()
    return (time.perf_counter() - t0) / n


def bench_step(repeats: int = 7) -> dict[str, Any]:
    zero = np.zeros(1, dtype=np.float32)
    pend = gym.make("Pendulum-v1")
    plain = gym.make("HydroServo-v0", scenario="example3")
    c1 = make_controller("C1", "example3")
    u_max = plain.unwrapped.scenario.u_max

    def c1_step() -> None:
        u = c1(plain.unwrapped.measurement)
        plain.step(np.array([u / u_max], dtype=np.float32))

    cases: dict[str, tuple[gym.Env, Callable[[], Any], int]] = {
        "pendulum": (pend, lambda: pend.step(zero), 2000),
        "hydro_zero_action": (plain, lambda: plain.step(zero), 2000),
        "hydro_c1_loop": (plain, c1_step, 2000),
    }
    residual_note = None
    periods_per_step = 1
    try:
        from agents.residual import make_residual_env
    except ImportError:
        make_residual_env = None
        residual_note = "agents.residual.make_residual_env not available: C1 loop timed instead"
    if make_residual_env is not None:
        import agents  # noqa: F401  (registers HydroServoResidual-v0)

        # one HydroServo-v0 step is one control period: the residual agent decides every period
        res = gym.make("HydroServoResidual-v0", scenario="example3", channel="voltage",
                       agent_period=0.001)
        res10 = gym.make("HydroServoResidual-v0", scenario="example3", channel="voltage",
                         agent_period=0.01)
        periods_per_step = 1
        cases["residual"] = (res, lambda: res.step(zero), 2000)
        cases["residual_10ms"] = (res10, lambda: res10.step(zero), 400)
    for env, step, n in cases.values():  # warm-up (compilation, caches)
        _per_step(env, step, min(n, 200))
    times: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(repeats):  # interleaved, so that a load change hits every case alike
        for name, (env, step, n) in cases.items():
            c1.reset()
            times[name].append(_per_step(env, step, n))
    med = {k: _median(v) for k, v in times.items()}
    main = "residual" if "residual" in med else "hydro_c1_loop"
    out: dict[str, Any] = {
        "step_vs_pendulum": med[main] / med["pendulum"],
        "step_vs_pendulum_from_min": min(times[main]) / min(times["pendulum"]),
        "step_vs_pendulum_case": main,
        "step_vs_pendulum_periods_per_step": periods_per_step if main == "residual" else 1,
        "step_us_median": {k: v * 1e6 for k, v in med.items()},
        "step_us_min": {k: min(v) * 1e6 for k, v in times.items()},
        "ratio_to_pendulum": {k: v / med["pendulum"] for k, v in med.items()},
    }
    if main == "residual":
        out["residual_10ms_per_control_period_vs_pendulum"] = med["residual_10ms"] / 10 / med["pendulum"]
    if residual_note:
        out["step_vs_pendulum_note"] = residual_note
    return out


# --------------------------------------------------------------------------- substeps_per_s
@njit
def _batch_loop(n_steps, x, work, normals, meas, out, u, n_sub, h, dt, plant, dist, noise, ref, bnd,
                error_scale):
    """n_steps control periods of each of the N plants (rows of x) under held commands u[i]."""
    n_ok = 0
    for k in range(n_steps):
        t = k * dt
        for i in range(x.shape[0]):
            st = control_step(t, x[i], u[i], n_sub, h, plant, dist, work[i], normals[i], noise, ref,
                              bnd, meas[i], error_scale, out[i])
            if st == STATUS_OK:
                n_ok += 1
    return n_ok


def bench_substeps(n_plants: int = 64, n_steps: int = 1000, repeats: int = 5) -> dict[str, Any]:
    sc = make_scenario("example3")
    c = CoreArrays.from_scenario(sc)
    rng = np.random.default_rng(0)
    # small commands of both signs: the plants move and stay inside the bounds for 1 s
    u = 0.05 * rng.uniform(-1.0, 1.0, n_plants)
    normals = rng.standard_normal((n_plants, 4))
    rates = []
    for r in range(repeats + 1):
        x = np.tile(c.x0, (n_plants, 1))
        work = np.stack([new_work() for _ in range(n_plants)])
        meas, out = np.zeros((n_plants, 12)), np.zeros((n_plants, 3))
        t0 = time.perf_counter()
        n_ok = _batch_loop(n_steps, x, work, normals, meas, out, u, c.n_sub, c.h, c.dt, c.plant,
                           c.dist, c.noise, c.ref, c.bounds, c.error_scale)
        el = time.perf_counter() - t0
        if r > 0:  # the first call compiles or loads the kernel
            rates.append(n_steps * c.n_sub * n_plants / el)
    res: dict[str, Any] = {"substeps_per_s": _median(rates), "substeps_per_s_max": max(rates),
                           "substeps_batch": {"n_plants": n_plants, "n_steps": n_steps,
                                              "n_sub": c.n_sub, "periods_ok": int(n_ok),
                                              "us_per_substep": 1e6 / _median(rates)}}
    # the same through the Python-facing vector env (one compiled call per step, noise drawn per env)
    from hydro_env.vector_env import HydroServoVectorEnv

    for n_env in (1, 64):
        venv = HydroServoVectorEnv(num_envs=n_env, scenario="example3")
        venv.reset(seed=0)
        act = np.zeros((n_env, 1), dtype=np.float32)
        venv.step(act)
        vt = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            for _ in range(500):
                venv.step(act)
            vt.append((time.perf_counter() - t0) / 500)
        res[f"vector_env_{n_env}_step_us"] = _median(vt) * 1e6
        res[f"vector_env_{n_env}_substeps_per_s"] = n_env * c.n_sub / _median(vt)
    return res


@njit
def _integration_loop(n_steps, x, u, n_sub, h, dt, plant, dist, work):
    """The plant alone over n_steps periods under the held commands u[k] (no controller)."""
    n_ok = 0
    for k in range(n_steps):
        if advance_period(k * dt, x, u[k], n_sub, h, plant, dist, work) == STATUS_OK:
            n_ok += 1
    return n_ok


def bench_period(repeats: int = 15) -> dict[str, Any]:
    """Where one closed-loop period goes (example3 without noise, 2000 periods, us per period,
    minimum over repeats): the integration alone under C1's recorded commands, and the whole
    rollout with the PID and with C1."""
    sc = make_scenario("example3", duration=2.0, **NOISE_OFF)
    c = CoreArrays.from_scenario(sc)
    u = rollout(make_controller("C1", sc), sc)[L_U][:-1].copy()
    times: dict[str, list[float]] = {"integration": [], "rollout_pid": [], "rollout_c1": []}
    pid, c1 = make_controller("PID", sc), make_controller("C1", sc)
    work = new_work()
    for r in range(repeats + 1):
        x = c.x0.copy()
        t0 = time.perf_counter()
        _integration_loop(c.n_steps, x, u, c.n_sub, c.h, c.dt, c.plant, c.dist, work)
        t_int = time.perf_counter() - t0
        t_pid, t_c1 = _timed(lambda: rollout(pid, sc)), _timed(lambda: rollout(c1, sc))
        if r > 0:  # the first call compiles or loads the kernel
            for k, v in (("integration", t_int), ("rollout_pid", t_pid), ("rollout_c1", t_c1)):
                times[k].append(v)
    us = {k: min(v) / c.n_steps * 1e6 for k, v in times.items()}
    return {"period_us": {**us, "integration_per_substep": us["integration"] / c.n_sub,
                          "n_sub": c.n_sub}}


# --------------------------------------------------------------------------- reproduce_paper_s
def bench_reproduce(runs: int = 2, timeout: float = 300.0) -> dict[str, Any]:
    """The first run is the figure; a second shows how much of it was numba compilation (the
    on-disk cache is shared with the sections before, so even the first run finds some kernels)."""
    if not (REPO / "experiments" / "reproduce_paper.py").exists():
        return {"reproduce_paper_s": None,
                "reproduce_paper_note": "experiments/reproduce_paper.py does not exist yet"}
    res = _reproduce_once(timeout)
    if res["reproduce_paper_s"] is not None:
        res["reproduce_paper_runs_s"] = [res["reproduce_paper_s"]]
        for _ in range(runs - 1):
            again = _reproduce_once(timeout)
            res["reproduce_paper_runs_s"].append(again["reproduce_paper_s"])
    return res


def _reproduce_once(timeout: float) -> dict[str, Any]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    with tempfile.TemporaryDirectory(prefix="bench_reproduce_") as tmp:
        t0 = time.perf_counter()
        try:
            proc = subprocess.run([sys.executable, "-m", "experiments.reproduce_paper", "--out", tmp],
                                  cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            return {"reproduce_paper_s": None,
                    "reproduce_paper_note": f"timed out after {timeout:.0f} s"}
        el = time.perf_counter() - t0
        n_files = sum(1 for _ in Path(tmp).iterdir())
    if proc.returncode != 0:
        return {"reproduce_paper_s": None, "reproduce_paper_failed_after_s": el,
                "reproduce_paper_note": f"exit {proc.returncode}: {proc.stderr[-2000:]}"}
    return {"reproduce_paper_s": el, "reproduce_paper_files": n_files}


# --------------------------------------------------------------------------- vs_solve_ivp
def _python_rhs(sc: Any) -> Callable[[float, np.ndarray, float], list[float]]:
    """The plant (ideal valve, no friction: example3's true plant) as a user writes it in Python."""
    p, d = sc.true_plant, sc.disturbance
    if p.valve_bandwidth_hz > 0.0 or p.coulomb_force > 0.0 or p.stribeck_force > 0.0:
        raise ValueError("the Python right-hand side covers the ideal valve without friction only")
    a, m, be0, b0, ct, ku = p.area, p.mass, p.bulk_modulus, p.damping + p.viscous_friction, \
        p.leakage, p.flow_gain
    v01, v02, ps, pr = p.v01, p.v02, p.supply_pressure, p.return_pressure

    def rhs(t: float, s: np.ndarray, u: float) -> list[float]:
        y, v, p1, p2 = s
        p1 = min(max(p1, pr), ps)
        p2 = min(max(p2, pr), ps)
        damping = b0 * (1.0 + d.damping_rel * math.sin(d.damping_omega * t))
        be = be0 * (1.0 + d.bulk_rel * math.sin(d.bulk_omega * t))
        d1 = d.force_amp * math.sin(d.force_omega * t)
        q1 = d.flow_amp * math.sin(d.flow_omega * t)
        q2 = d.flow_amp * math.cos(d.flow_omega * t)
        if u >= 0.0:
            r1, r2 = math.sqrt(max(ps - p1, 0.0)), math.sqrt(max(p2 - pr, 0.0))
        else:
            r1, r2 = math.sqrt(max(p1 - pr, 0.0)), math.sqrt(max(ps - p2, 0.0))
        pl = p1 - p2
        return [v, (a * pl - damping * v + d1) / m,
                be / (v01 + a * y) * (-a * v - ct * pl + ku * u * r1 + q1),
                be / (v02 - a * y) * (a * v + ct * pl - ku * u * r2 - q2)]

    return rhs


def _ivp_closed_loop(sc: Any, method: str, rtol: float, atol: np.ndarray,
                     rhs: Callable[..., Any], max_step: float = math.inf) -> tuple[np.ndarray, int]:
    """C1 on sc with solve_ivp over each control period (zero-order hold); states at the periods."""
    from scipy.integrate import solve_ivp

    c = CoreArrays.from_scenario(sc)
    ctrl = make_controller("C1", sc)
    ctrl.reset()
    s = c.x0[:4].copy()
    xs, meas, normals = c.x0.copy(), np.zeros(12), np.zeros(4)
    states = np.zeros((c.n_steps + 1, 4))
    states[0] = s
    nfev = 0
    for k in range(c.n_steps):
        t = k * c.dt
        xs[:4] = s
        observe(t, xs, normals, c.noise, c.ref, c.bounds, meas)
        u = min(max(ctrl(meas) / c.u_max, -1.0), 1.0) * c.u_max
        sol = solve_ivp(rhs, (t, t + c.dt), s, method=method, rtol=rtol, atol=atol, args=(u,),
                        max_step=max_step)
        s = sol.y[:, -1]
        states[k + 1] = s
        nfev += sol.nfev
    return states, nfev


def _timed(f: Callable[[], Any]) -> float:
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def bench_solve_ivp(duration: float = 2.0, repeats: int = 7, inner: int = 5) -> dict[str, Any]:
    sc = make_scenario("example3", duration=duration, **NOISE_OFF)
    c = CoreArrays.from_scenario(sc)
    rhs = _python_rhs(sc)
    # the Python right-hand side is the compiled one
    x, dbuf, dx = np.array([0.01, 0.02, 3.1e6, 3.9e6, 0.0]), np.zeros(5), np.zeros(5)
    for u in (3.0, -2.0):
        x[4] = u
        plant_rhs(0.37, x, u, c.plant, c.dist, dbuf, dx)
        if not np.allclose(rhs(0.37, x[:4], u), dx[:4], rtol=1e-12, atol=0.0):
            raise AssertionError("the Python right-hand side differs from hydro_env.dynamics")

    def ours() -> np.ndarray:
        tr = rollout(make_controller("C1", sc), sc, seed=0)
        return np.stack([tr[L_Y], tr[L_V], tr[L_P1], tr[L_P2]], axis=1)

    ours()  # compile / load
    x_ours = ours()
    mag = np.array([1e-2, 1e-1, 1e6, 1e6])  # state magnitudes: m, m/s, Pa, Pa
    t0 = time.perf_counter()
    x_ref, nfev_ref = _ivp_closed_loop(sc, "DOP853", 1e-10, 1e-10 * mag, rhs)
    t_ref = time.perf_counter() - t0
    scale = np.maximum(np.abs(x_ref).max(axis=0), 1e-300)

    def errors(xa: np.ndarray) -> tuple[float, float]:
        """max |y - y_ref| [m] and the max over states of the error relative to the state's range."""
        diff = np.abs(xa - x_ref).max(axis=0)
        return float(diff[0]), float((diff / scale).max())

    e_ours_y, e_ours = errors(x_ours)
    sc1 = make_scenario("example3", duration=duration, substep=sc.control_period, **NOISE_OFF)

    def ours_1ms() -> np.ndarray:
        tr = rollout(make_controller("C1", sc1), sc1, seed=0)
        return np.stack([tr[L_Y], tr[L_V], tr[L_P1], tr[L_P2]], axis=1)

    ours_1ms()
    x_ours1 = ours_1ms()
    e1_y, e1 = errors(x_ours1)
    # RK45 settings in order of cost: tolerances first (max_step unbounded), then max_step dt/n.
    # Each setting is run once for its error; the two rules below pick from this scan.
    scan: list[dict[str, Any]] = []
    for n in (1, 2, 3, 4):
        for rtol in RTOLS:
            t0 = time.perf_counter()
            xs, nfev = _ivp_closed_loop(sc, "RK45", rtol, rtol * mag, rhs, c.dt / n if n > 1 else math.inf)
            el = time.perf_counter() - t0
            ey, e = errors(xs)
            scan.append({"rtol": rtol, "atol": (rtol * mag).tolist(), "max_step_s": c.dt / n,
                         "steps_per_period_at_least": n, "time_s": el, "nfev": nfev,
                         "error_y_m": ey, "error_rel": e})
            if e <= e_ours or n > 1:  # with max_step the tolerances do not bind: one rtol is enough
                break
        if scan[-1]["error_rel"] <= e_ours:
            break
    # the headline: the cheapest setting at least as accurate as ours
    strict = next((r for r in scan if r["error_rel"] <= e_ours), scan[-1])
    # tolerances alone (the loosest rtol within ERROR_MATCH of our error, max_step unbounded)
    tol_only = next((r for r in scan if r["steps_per_period_at_least"] == 1
                     and r["error_rel"] <= ERROR_MATCH * e_ours),
                    [r for r in scan if r["steps_per_period_at_least"] == 1][-1])

    def rk45(setting: dict[str, Any]) -> Callable[[], Any]:
        ms = setting["max_step_s"] if setting["steps_per_period_at_least"] > 1 else math.inf
        return lambda: _ivp_closed_loop(sc, "RK45", setting["rtol"], np.array(setting["atol"]),
                                        rhs, ms)

    # timing: repeats interleaved (ours, ours at 1 ms, both RK45 settings), so that a change of
    # load hits all alike; each of ours is the median of `inner` back-to-back runs (~2 ms each)
    t_strict, t_tol, t_ours, t_ours1 = [], [], [], []
    for _ in range(repeats):
        t_ours.append(_median([_timed(ours) for _ in range(inner)]))
        t_ours1.append(_median([_timed(ours_1ms) for _ in range(inner)]))
        t_strict.append(_timed(rk45(strict)))
        t_tol.append(_timed(rk45(tol_only)))
    return {
        "vs_solve_ivp": _median(t_strict) / _median(t_ours),
        "vs_solve_ivp_from_min": min(t_strict) / min(t_ours),
        "vs_solve_ivp_tolerances_only": _median(t_tol) / _median(t_ours),
        # our 1 ms sub-step (7.5e-10) is less accurate than RK45 at any setting: its cheapest one
        "vs_solve_ivp_substep_1ms": _median(t_tol) / _median(t_ours1),
        "solve_ivp": {
            "closed_loop": f"C1 on example3 without noise, {duration} s, {c.n_steps} periods of "
                           f"{c.dt} s, zero-order hold",
            "ours_s": _median(t_ours), "ours_runs_s": t_ours, "ours_substep_s": c.h,
            "ours_error_y_m": e_ours_y, "ours_error_rel": e_ours,
            "ours_substep_1ms_s": _median(t_ours1), "ours_substep_1ms_error_y_m": e1_y,
            "ours_substep_1ms_error_rel": e1,
            "rk45": {**strict, "time_s": _median(t_strict), "runs_s": t_strict},
            "rk45_tolerances_only": {**tol_only, "time_s": _median(t_tol), "runs_s": t_tol},
            "rk45_scan": scan, "repeats": repeats, "inner": inner,
            "reference": {"method": "DOP853", "rtol": 1e-10, "atol": (1e-10 * mag).tolist(),
                          "time_s": t_ref, "nfev": nfev_ref},
            "error_definition": "max over the control instants of |x - x_ref| divided by the "
                                "state's largest |x_ref|, max over y, v, P1, P2 (error_rel); "
                                "error_y_m is the position's in metres",
        },
    }


# --------------------------------------------------------------------------- sac_env_fraction
class StepTimer(gym.Wrapper):
    """Accumulates the wall time spent in the wrapped env's step()."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.step_time = 0.0
        self.steps = 0

    def step(self, action: Any):
        t0 = time.perf_counter()
        result = self.env.step(action)
        self.step_time += time.perf_counter() - t0
        self.steps += 1
        return result


def bench_sac(total_timesteps: int = 2000) -> dict[str, Any]:
    import torch
    from stable_baselines3 import SAC

    torch.set_num_threads(1)
    try:
        from agents.residual import make_residual_env

        env = make_residual_env(scenario="example3", channel="voltage")
        which = "residual voltage channel on example3"
    except ImportError:
        env = gym.make("HydroServo-v0", scenario="example3")
        which = "HydroServo-v0 example3"
    timed = StepTimer(env)
    model = SAC("MlpPolicy", timed, policy_kwargs={"net_arch": [64, 64]}, learning_starts=200,
                train_freq=1, seed=0, verbose=0, device="cpu")
    t0 = time.perf_counter()
    model.learn(total_timesteps=total_timesteps)
    wall = time.perf_counter() - t0
    return {"sac_env_fraction": timed.step_time / wall,
            "sac": {"env": which, "timesteps": total_timesteps, "wall_s": wall,
                    "env_step_s": timed.step_time, "env_steps": timed.steps,
                    "env_step_us": 1e6 * timed.step_time / max(timed.steps, 1),
                    "torch_threads": torch.get_num_threads()}}


# --------------------------------------------------------------------------- first import
FIRST_USE = """
import time
t0 = time.perf_counter()
import gymnasium as gym, hydro_env, agents
from agents.controller import make_controller
from agents.policy import ScriptedPolicy
from agents.rollout import rollout
env = gym.make("HydroServo-v0", scenario="example3")
obs, _ = env.reset(seed=0)
policy = ScriptedPolicy("C1", env)
env.step(policy.predict(obs)[0])
sc = env.unwrapped.scenario
rollout(make_controller("C1", sc), sc, duration=0.01)
print(time.perf_counter() - t0)
"""


def bench_import() -> dict[str, Any]:
    """Import, one C1 step on the env and one batch rollout, in a fresh process: with an empty
    numba cache (everything compiles) and again with the cache that run left."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        times = []
        for _ in range(2):
            r = subprocess.run([sys.executable, "-c", FIRST_USE], cwd=REPO, env=env,
                               capture_output=True, text=True, timeout=600, check=True)
            times.append(float(r.stdout.strip().splitlines()[-1]))
    return {"first_import_s": {"cold_cache": times[0], "warm_cache": times[1]}}


# --------------------------------------------------------------------------- driver
def machine() -> dict[str, Any]:
    import numba
    import scipy
    import stable_baselines3
    import torch

    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    return {"platform": platform.platform(), "machine": platform.machine(), "cpu": cpu,
            "cpu_count": os.cpu_count(), "cpus_usable": usable,
            "python": platform.python_version(), "numba": numba.__version__,
            "numpy": np.__version__, "scipy": scipy.__version__, "gymnasium": gym.__version__,
            "stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__,
            "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None}


def _verdict(name: str, value: float | None) -> str:
    op, target = TARGETS[name]
    if value is None:
        return f"{name:18s} = n/a          (target {op} {target:g})"
    ok = value <= target if op == "<=" else value >= target
    return f"{name:18s} = {value:<12.4g} (target {op} {target:g}: {'met' if ok else 'NOT met'})"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, type=Path, help="JSON file to write")
    ap.add_argument("--skip-reproduce", action="store_true",
                    help="do not time experiments.reproduce_paper (recorded as null)")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    result: dict[str, Any] = {"machine": machine(), "targets": {k: list(v) for k, v in TARGETS.items()}}
    sections = [("step", bench_step), ("substeps", bench_substeps), ("period", bench_period),
                ("solve_ivp", bench_solve_ivp),
                ("sac", bench_sac), ("import", bench_import)]
    if not args.skip_reproduce:
        sections.append(("reproduce_paper", bench_reproduce))
    else:
        result["reproduce_paper_s"] = None
        result["reproduce_paper_note"] = "skipped (--skip-reproduce)"
    timings = {}
    for name, fn in sections:
        t0 = time.perf_counter()
        result.update(fn())
        timings[name] = time.perf_counter() - t0
        print(f"[bench] {name} done in {timings[name]:.1f} s", flush=True)
    result["section_wall_s"] = timings
    result["bench_wall_s"] = time.perf_counter() - t_start
    result["machine"]["load_average_end"] = (list(os.getloadavg()) if hasattr(os, "getloadavg")
                                             else None)
    atomic_write_json(args.out, result)
    for name in TARGETS:
        print(_verdict(name, result.get(name)))
    if result.get("vs_solve_ivp_tolerances_only") is not None:
        print(f"  (vs_solve_ivp_tolerances_only = {result['vs_solve_ivp_tolerances_only']:.4g}: RK45 by "
              f"tolerances alone, less accurate than ours; vs_solve_ivp_substep_1ms = "
              f"{result['vs_solve_ivp_substep_1ms']:.4g})")
    print(f"wrote {args.out} in {result['bench_wall_s']:.1f} s")
    return result


if __name__ == "__main__":
    main()
