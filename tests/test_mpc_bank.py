"""The multiple-model MPC (``valve_bank_hz``, the ``MPC-adaptive`` entry): a bank of EKFs that differ
in their valve model, scored by the likelihood of their innovations."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import hydro_env  # noqa: F401  (registers HydroServo-v0)
from agents.controller import make_controller
from agents.mpc import (
    NX,
    NZ,
    S_VALVE,
    ST_NONFINITE,
    MPCParams,
    bank_period,
    kf_init,
    window_error,
)
from agents.rollout import L_U, rollout
from hydro_env.dynamics import plant_derivatives
from hydro_env.measurement import M_P1, M_P2, M_T, M_V, M_Y, MEASUREMENT_FIELDS
from hydro_env.scenarios import make_scenario

BANK = (120.0, 60.0, 40.0, 30.0, 20.0)


def test_a_bank_of_one_member_is_the_fixed_mpc():
    sc = make_scenario("mismatch_valve", duration=0.3)
    fixed = rollout(make_controller("MPC", sc), sc, seed=4)
    bank = rollout(make_controller("MPC", sc, valve_bank_hz=(60.0,)), sc, seed=4)
    np.testing.assert_array_equal(fixed[L_U], bank[L_U])
    assert bank.stats["bank_share_60hz"] == 1.0


@pytest.mark.parametrize("valve_hz,members", [(25.0, {20.0, 30.0}), (0.0, {60.0, 120.0})])
def test_the_bank_settles_on_the_members_nearest_the_true_valve(valve_hz, members):
    """A 25 Hz valve between the 20 and 30 Hz members: after 0.5 s the QP runs on them. An ideal valve:
    never a slow member (the start member, 60 Hz, or the fastest; the switch needs a prediction error
    halved, which the 120 Hz member does not reach here)."""
    sc = make_scenario("mismatch", duration=1.0, valve_bandwidth_hz=valve_hz)
    tr = rollout(make_controller("MPC", sc, valve_bank_hz=BANK), sc, seed=2)
    used = tr.diag[500:, S_VALVE]
    assert np.isin(used, sorted(members)).mean() > 0.95, np.unique(used, return_counts=True)


def test_the_window_error_is_that_of_a_tight_solve_ivp_prediction():
    """window_error's RK4 prediction against scipy's solve_ivp (rtol 1e-10) of the same model from
    the same state under the same commands: given that prediction as the measurement, the error
    over the sensor noise is below 1e-6 (a 2 ms RK4 step would be far off on a 5 ms valve)."""
    sc = make_scenario("mismatch_valve", duration=0.05)
    c = make_controller("MPC", sc, valve_bandwidth_hz=30.0)
    p = c.model
    snap = np.array([0.01, 0.02, 5e6, 3e6, 1.0, 20.0, 1e-6, -1e-6])
    wu = np.array([2.0, 2.0, -1.0, 3.0, 3.0, 0.5, 0.0, -2.0, 1.0, 4.0])
    dt, t0 = c.dt, 0.3

    def rhs(t, x, u):
        return plant_derivatives(*x, u, p, 1.0, 1.0, snap[5], snap[6], snap[7], True)

    x = snap[:NX].copy()
    for j, u in enumerate(wu):
        x = solve_ivp(rhs, (t0 + j * dt, t0 + (j + 1) * dt), x, args=(u,), rtol=1e-10, atol=1e-12,
                      method="LSODA").y[:, -1]
    meas = np.zeros(len(MEASUREMENT_FIELDS))
    meas[[M_Y, M_V, M_P1, M_P2]] = x[:4]
    n_sub = 1
    err = window_error(snap, wu, t0, dt, n_sub, p, c.dist, False, meas, c.sig)
    assert err < 1e-6
    meas[M_P1] += c.sig[2]  # one standard deviation on one channel adds one
    shifted = window_error(snap, wu, t0, dt, n_sub, p, c.dist, False, meas, c.sig)
    assert shifted == pytest.approx(1.0, abs=1e-2)


def test_the_bank_scores_are_the_forgotten_means_of_each_members_log_window_error():
    sc = make_scenario("mismatch_valve", duration=0.2)
    c = make_controller("MPC", sc, valve_bank_hz=(60.0, 20.0))
    n_window = c.window_u.shape[0]
    env = gym.make("HydroServo-v0", scenario=sc).unwrapped
    env.reset(seed=5)
    expected = np.zeros(2)
    c(env.measurement)
    snaps, t0, us = c.snaps.copy(), env.measurement[M_T], []
    for k in range(1, 3 * n_window + 1):
        us.append(c.state[NZ])
        env.step(np.array([c.state[NZ] / 10.0]))
        meas = env.measurement
        c(meas)
        if k % n_window == 0:
            err = [window_error(snaps[i], np.array(us), t0, c.dt, 1, c.bank[i], c.dist, False, meas, c.sig)
                   for i in range(2)]
            expected = c.forget * expected + (1.0 - c.forget) * np.log(np.array(err) + 1e-12)
            np.testing.assert_allclose(c.scores, expected, rtol=1e-12)
            np.testing.assert_array_equal(c.snaps, c.zs)  # the next window starts from the estimates
            snaps, t0, us = c.snaps.copy(), meas[M_T], []
        else:
            np.testing.assert_array_equal(c.scores, expected)


def test_a_diverged_member_restarts_and_a_diverged_chosen_one_reports_nonfinite():
    sc = make_scenario("example3", duration=0.05)
    c = make_controller("MPC", sc, valve_bank_hz=(60.0, 20.0))
    env = gym.make("HydroServo-v0", scenario=sc).unwrapped
    env.reset(seed=0)
    meas = env.measurement
    c(meas)
    zs, covs, scores = c.zs.copy(), c.covs.copy(), np.array([1.0, 2.0])
    zs[1, 0] = math.nan
    window = (c.snaps.copy(), c.window_u.copy(), c.window_t.copy())
    args = (c.state[NZ], c.dt, c.params, c.bank, c.dist, False, c.sig, c.wq, c.useq.copy(), c.nu.copy(),
            c.forget, c.log_ratio)
    u, _, status, chosen = bank_period(meas, zs, covs, *window, scores, 0, False, *args)
    assert math.isfinite(u) and status != ST_NONFINITE and chosen == 0
    fresh, fresh_cov = np.empty(NZ), np.empty((NZ, NZ))
    kf_init(meas, fresh, fresh_cov, c.sig)
    np.testing.assert_array_equal(zs[1], fresh)
    assert scores[1] == scores[0]  # scored as the worst finite member, here the only one
    zs[0, 0] = math.nan
    u, _, status, chosen = bank_period(meas, zs, covs, *window, scores, 0, False, *args)
    assert math.isnan(u) and status == ST_NONFINITE and chosen == 0


@pytest.mark.parametrize("kw,match", [
    ({"valve_bank_hz": (60.0, 60.0)}, r"^valve_bank_hz = \(60\.0, 60\.0\) repeats a member"),
    ({"valve_bank_hz": (40.0, 20.0)}, r"^valve_bandwidth_hz = 60\.0 is not in valve_bank_hz"),
    ({"valve_bank_hz": (60.0, 1e6)}, r"^valve_bank_hz member = 1000000\.0 is outside the allowed range"),
    ({"bank_memory_s": 0.01}, r"^bank_memory_s = 0\.01 is outside the allowed range \[0\.02, 100"),
    ({"bank_window_s": 0.0}, r"^bank_window_s = 0\.0 is outside the allowed range"),
    ({"bank_switch_ratio": 0.0}, r"^bank_switch_ratio = 0\.0 is outside the allowed range \(0"),
])
def test_bad_bank_settings_are_refused_in_one_line(kw, match):
    with pytest.raises(ValueError, match=match):
        MPCParams(**kw)


def test_the_oracle_refuses_a_bank():
    with pytest.raises(ValueError, match=r"valve_bank_hz = \(60\.0,\) for MPC-oracle.*allowed: \(\)"):
        make_controller("MPC-oracle", "example3", valve_bank_hz=(60.0,))


def test_the_design_checks_table_reads_its_rows_as_run_or_from_json():
    """bank_design_table on synthetic rows: the geometric mean and worst ratio to the MPC, the worst
    to C1-AW, the count over 1.1 x C1-AW and the failures; the same from the rows' JSON form."""
    import json as _json

    from experiments import mpc_suites as ms

    rows = []
    for f in ms.DRAW_FAMILIES:
        for k, seed in enumerate(ms.DRAW_SEEDS[:4]):
            for c, kw in ms.DRAW_VARIANTS:
                az = {"C1-AW": 10.0, "MPC": 1.0}.get(c, 2.0 if k == 0 else 0.5)
                rows.append({"family": f, "seed": seed, "controller": c, "settings": kw, "Az": az,
                             "failed": c == "MPC-adaptive" and k == 1, "solve_cpu_ms_median": 0.1 * (k + 1),
                             "solve_cpu_ms_p99": 0.2 * (k + 1)})
    table = ms.bank_design_table(rows)
    again = ms.bank_design_table(_json.loads(_json.dumps(rows)))
    assert again == table
    v = table["envelope-ood"]["MPC-adaptive"]
    assert v["geo_vs_mpc"] == pytest.approx((2.0 * 0.5 ** 3) ** 0.25)
    assert (v["worst_vs_mpc"], v["worst_vs_c1_aw"], v["over_1.1_c1_aw"], v["failed"]) == (2.0, 0.2, 0, 1)
    assert (v["solve_cpu_ms_median"], v["solve_cpu_ms_p99_worst"]) == pytest.approx((0.25, 0.8))
    assert table["envelope-random"]["MPC"]["geo_vs_mpc"] == 1.0
    assert "| envelope-ood | MPC-adaptive | 0.5 | 0.707 | 2.00 | 0.20 | 0 | 1 | 0.250 | 0.800 |" in \
        ms.bank_design_markdown(table, 1.0)
