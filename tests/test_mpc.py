"""MPC and MPC-oracle (issue 31): bounded finite commands whatever they are fed, tracking, the oracle's
equality with the MPC on an exact model, the fallback, the settings' checks, and the model's
linearisation and the QP solver against CasADi."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import hydro_env  # noqa: F401  (registers HydroServo-v0)
from agents.controller import make_controller
from agents.mpc import (
    NX,
    S_VALVE,
    ST_NONFINITE,
    MPCController,
    MPCParams,
    dual_cd,
    model_jacobian,
    model_step,
)
from agents.policy import ScriptedPolicy
from agents.rollout import L_E, L_U, rollout
from hydro_env.measurement import M_F1, M_F2, M_T, M_Y, M_YD, MEASUREMENT_FIELDS, N_MEAS
from hydro_env.scenarios import make_scenario

QUIET = dict(sigma_y=0.0, sigma_v=0.0, sigma_p1=0.0, sigma_p2=0.0)
NO_DIST = dict(damping_rel=0.0, bulk_rel=0.0, force_amp=0.0, flow_amp=0.0)


@pytest.fixture(scope="module")
def meas0() -> np.ndarray:
    env = gym.make("HydroServo-v0", scenario="example3").unwrapped
    env.reset(seed=0)
    for _ in range(50):
        env.step(np.array([0.03]))
    return env.measurement


@pytest.mark.parametrize("name", ["MPC", "MPC-adaptive", "MPC-oracle"])
def test_commands_are_finite_and_within_the_input_bound_whatever_the_measurement(name, meas0):
    c = make_controller(name, "mismatch_valve")
    assert isinstance(c, MPCController) and c.config.u_limit == 10.0
    c(meas0)
    for ch in range(N_MEAS):
        for bad in (math.nan, math.inf, -math.inf, 1e300, -1e300):
            m = meas0.copy()
            m[ch] = bad
            u = c(m)
            assert math.isfinite(u) and abs(u) <= 10.0, (MEASUREMENT_FIELDS[ch], bad, u)
    for y in (meas0[M_F2] + 0.5, -meas0[M_F1] - 0.5, meas0[M_YD] + 0.1):  # outside the bounds, far off
        m = meas0.copy()
        m[M_Y] = y
        c.reset()
        for k in range(5):
            m[M_T] = meas0[M_T] + k * 1e-3
            u = c(m)
            assert math.isfinite(u) and abs(u) <= 10.0
    assert c.fallbacks <= 1  # a 1e300 measurement may leave the model's range once


def test_a_dropout_uses_the_last_finite_value_and_before_any_gives_0_v(meas0):
    seen, unseen = make_controller("MPC", "example3"), make_controller("MPC", "example3")
    bad = meas0.copy()
    bad[M_Y] = math.nan
    assert seen(bad) == 0.0 and not seen.state[:S_VALVE].any() and seen.held_periods == 0
    seen(meas0), unseen(meas0)
    assert seen(bad) == unseen(meas0) and np.array_equal(seen.state, unseen.state)
    assert (seen.held_periods, unseen.held_periods) == (1, 0)


def test_nominal_noise_free_tracking_reaches_the_noise_floor():
    """Example 3's sine on the paper's plant, no noise, no disturbance: measured max |e| over
    0.5-1.5 s 7.6e-8 m (the MPC's 60 Hz valve model on an ideal valve; 4.7e-8 m with an ideal valve
    model, C1-AW 7.6e-5 m); bound 5e-7 m, a fortieth of Example 3's position noise (2e-5 m)."""
    sc = make_scenario("example3", duration=1.5, **QUIET, **NO_DIST)
    tr = rollout(make_controller("MPC", sc), sc, seed=0)
    assert tr.status == 0 and tr.stats["fallbacks"] == 0
    assert np.abs(tr[L_E][500:]).max() < 5e-7
    assert np.abs(tr[L_U]).max() <= sc.u_max


def test_the_oracle_equals_the_mpc_without_mismatch():
    """No mismatch, friction, valve lag or disturbance: the oracle's model is the MPC's (with the
    same model settings), so the commands are identical."""
    sc = make_scenario("example3", duration=0.3, **NO_DIST)
    mpc = rollout(make_controller("MPC", sc, valve_bandwidth_hz=0.0), sc, seed=3)
    oracle = rollout(make_controller("MPC-oracle", sc, substep=2e-3, r_du=1e-3), sc, seed=3)
    np.testing.assert_array_equal(mpc[L_U], oracle[L_U])
    # with a mismatch they differ: the oracle's model is the true plant
    sm = make_scenario("mismatch", duration=0.3)
    a = rollout(make_controller("MPC", sm, valve_bandwidth_hz=0.0), sm, seed=3)
    b = rollout(make_controller("MPC-oracle", sm, substep=2e-3, r_du=1e-3), sm, seed=3)
    assert not np.array_equal(a[L_U], b[L_U])


@pytest.mark.parametrize("name", ["MPC", "MPC-adaptive"])
def test_a_failed_solve_falls_back_to_c1_aw_and_is_counted(name):
    """Every third period fails; every second failure also diverges the estimate (the bank's too),
    which the controller restores before the next period."""
    sc = make_scenario("example3", duration=0.05)
    c = make_controller(name, sc)
    ref = make_controller("C1-AW", sc)
    solve = c.solver
    calls = [0]

    def flaky(*args):
        calls[0] += 1
        if calls[0] % 3 == 0:
            if calls[0] % 6 == 0:
                args[1][:] = math.nan
                if c.bank is not None:
                    c.zs[:] = math.nan
            return math.nan, 0, ST_NONFINITE
        return solve(*args)

    c.solver = flaky
    env = gym.make("HydroServo-v0", scenario=sc).unwrapped
    env.reset(seed=0)
    ref.reset()
    fallbacks = 0
    for k in range(30):
        m = env.measurement
        u_ref = ref(m)
        u = c(m)
        if (k + 1) % 3 == 0:
            fallbacks += 1
            assert u == min(max(u_ref, -10.0), 10.0)
            assert np.isfinite(c.state).all() and (c.bank is None or np.isfinite(c.zs).all())
        env.step(np.array([u / 10.0]))
    assert c.fallbacks == fallbacks == 10 and c.stats()["fallbacks"] == 10


@pytest.mark.parametrize("field,value,match", [
    ("horizon", 0, r"^horizon = 0 is outside the allowed range \[1, 200\]"),
    ("q_y", -1.0, r"^q_y = -1\.0 is outside the allowed range"),
    ("r_du", -1e-3, r"^r_du = "),
    ("solver", "ipopt", r"solver.*'ipopt'.*dual-cd"),
    ("interval", 0.0, r"^interval = 0\.0 "),
    ("u_limit", 0.0, r"^u_limit = 0\.0 "),
    ("valve_bandwidth_hz", 1e6, r"^valve_bandwidth_hz = "),
])
def test_bad_settings_are_refused_naming_the_field(field, value, match):
    with pytest.raises((ValueError, TypeError), match=match):
        MPCParams(**{field: value})
    with pytest.raises((ValueError, TypeError), match=match):
        make_controller("MPC", "example3", **{field: value})


def test_all_weights_zero_is_refused():
    with pytest.raises(ValueError, match="at least one weight"):
        MPCParams(q_y=0.0, q_v=0.0, r_u=0.0, r_du=0.0)


def test_policy_and_rollout_give_the_same_commands():
    sc = make_scenario("mismatch", duration=0.1)
    tr = rollout(make_controller("MPC", sc), sc, seed=5)
    env = gym.make("HydroServo-v0", scenario=sc)
    policy = ScriptedPolicy("MPC", env)
    obs, _ = env.reset(seed=5)
    us = []
    for _ in range(tr.n_steps):
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        us.append(info["u"])
        if terminated or truncated:
            break
    np.testing.assert_array_equal(us, tr[L_U][:len(us)])
    assert tr.stats["periods"] == tr.n_steps and tr.stats["solve_ms_median"] > 0.0


def _casadi_rk4(ca, p, x, u, T, n_sub):
    """The paper's plant (u > 0 branch, no friction, ideal valve) integrated by RK4 in CasADi."""
    a, m, be, b, ct, ku, v01, v02, ps, pr = (p[i] for i in range(10))

    def rhs(s):
        y, v, p1, p2 = s[0], s[1], s[2], s[3]
        pl = p1 - p2
        v1, v2 = v01 + a * y, v02 - a * y
        return ca.vertcat(v, (a * pl - b * v) / m,
                          be / v1 * (-a * v - ct * pl + ku * u * ca.sqrt(ps - p1)),
                          be / v2 * (a * v + ct * pl - ku * u * ca.sqrt(p2 - pr)))

    h = T / n_sub
    s = x
    for _ in range(n_sub):
        k1 = rhs(s)
        k2 = rhs(s + 0.5 * h * k1)
        k3 = rhs(s + 0.5 * h * k2)
        k4 = rhs(s + h * k3)
        s = s + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


def test_the_linearisation_matches_casadi():
    ca = pytest.importorskip("casadi")
    p = make_scenario("example3").plant.to_array()
    x0 = np.array([0.01, 0.02, 4.0e6, 3.0e6, 0.0])
    u0, T, n_sub = 1.5, 2e-3, 2
    xn, A, B, E = np.empty(NX), np.empty((NX, NX)), np.empty(NX), np.empty((3, NX))[:0].reshape(0, 3)
    off = np.zeros(3)
    model_jacobian(x0, u0, 0.0, T, n_sub, p, np.zeros(8), False, off, xn, A, B, np.empty((0, 3)))
    xs, us = ca.SX.sym("x", 4), ca.SX.sym("u")
    f = _casadi_rk4(ca, p, xs, us, T, n_sub)
    fun = ca.Function("f", [xs, us], [f, ca.jacobian(f, xs), ca.jacobian(f, us)])
    fx, jx, ju = (np.array(v) for v in fun(x0[:4], u0))
    out = np.empty(NX)
    model_step(x0, u0, 0.0, T, n_sub, p, np.zeros(8), False, off, out)
    np.testing.assert_allclose(out[:4], fx.ravel(), rtol=1e-12, atol=1e-9)
    scale = np.array([1e-4, 1e-3, 1e4, 1e4])  # compare in the estimator's units
    np.testing.assert_allclose(A[:4, :4] * scale / scale[:, None], jx * scale / scale[:, None],
                               rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(B[:4] / scale, ju.ravel() / scale, rtol=1e-4, atol=1e-5)
    del E


def test_the_dual_solver_matches_casadi_qp():
    """A random strictly convex QP with a hard box and soft (exact L1) rows, two of them infeasible
    together with the box: the dual coordinate descent against CasADi's qrqp on the slack form."""
    ca = pytest.importorskip("casadi")
    rng = np.random.default_rng(0)
    n = 8
    M = rng.normal(size=(n, n))
    H = M @ M.T + 0.1 * np.eye(n)
    f = rng.normal(size=n) * 5.0
    S = np.tril(rng.normal(size=(n, n)))
    G = np.vstack([np.eye(n), S])
    lo = np.concatenate([-np.ones(n), -0.5 * np.ones(n)])
    hi = np.concatenate([np.ones(n), 0.5 * np.ones(n)])
    hi[n + 2], lo[n + 2] = -20.0, -21.0  # out of reach with |u| <= 1: only the penalty keeps it feasible
    rho = np.concatenate([np.full(n, np.inf), np.full(n, 3.0)])
    nu = np.zeros(2 * n)
    u, sweeps, ok = dual_cd(H, f, G, lo, hi, rho, np.ones(2 * n), nu, 100_000, 1e-12)
    assert ok
    x = ca.SX.sym("x", 2 * n)  # u, then one slack per soft row
    uu, s = x[:n], x[n:]
    obj = 0.5 * ca.mtimes([uu.T, H, uu]) + ca.dot(f, uu) + 3.0 * ca.sum1(s)
    g = ca.vertcat(ca.mtimes(S, uu) - s, ca.mtimes(S, uu) + s)
    solver = ca.qpsol("qp", "qrqp", {"x": x, "f": obj, "g": g}, {"print_iter": False, "print_header": False})
    inf = np.full(n, np.inf)
    res = solver(lbx=np.concatenate([-np.ones(n), np.zeros(n)]), ubx=np.concatenate([np.ones(n), inf]),
                 lbg=np.concatenate([-inf, lo[n:]]), ubg=np.concatenate([hi[n:], inf]))
    np.testing.assert_allclose(u, np.array(res["x"]).ravel()[:n], atol=1e-6)
    assert np.all(np.abs(u) <= 1.0 + 1e-9)


@pytest.mark.parametrize("name", ["MPC", "MPC-adaptive", "MPC-oracle"])
def test_a_command_beyond_u_limit_is_clipped_to_it(name, meas0):
    """A 1 mV bound, far below what the MPC asks 5 mm above the reference: the command is -1 mV
    (to the QP's tolerance: its sweep budget may end 1e-12 V inside the bound)."""
    c = make_controller(name, "example3", u_limit=1e-3)
    m = meas0.copy()
    m[M_Y] = m[M_YD] + 5e-3
    for k in range(5):
        m[M_T] = meas0[M_T] + k * 1e-3
        u = c(m)
        assert -1e-3 <= u < -0.999e-3, (k, u)


@pytest.mark.costly(6)
def test_the_suites_job_owns_its_folder_and_keeps_its_episodes_there(tmp_path, capsys):
    """experiments.mpc_suites on one condition: summary, owner.json and the per-episode cache inside
    --out; another job's folder is refused before any work and left as it was."""
    import json

    from experiments import mpc_suites

    out = tmp_path / "mpc"
    assert mpc_suites.main(["--out", str(out), "--controller", "MPC", "--suite", "envelope-v0",
                            "--limit", "1", "--workers", "1"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["groups"]["envelope-v0"]["aggregate"]["MPC"]["violation_rate"] == 0.0
    assert json.loads((out / "owner.json").read_text())["job"] == "mpc_suites"
    assert len(list((out / "episodes" / "MPC").iterdir())) == 1
    other = tmp_path / "evaluation"
    other.mkdir()
    (other / "owner.json").write_text(json.dumps({"job": "evaluate", "identity": {}}))
    with pytest.raises(SystemExit) as e:
        mpc_suites.main(["--out", str(other), "--controller", "MPC", "--limit", "1"])
    assert e.value.code == 2 and "another job's output" in capsys.readouterr().err
    assert sorted(p.name for p in other.iterdir()) == ["owner.json"]
