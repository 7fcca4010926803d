"""Every scripted controller's command is finite and inside +-u_limit, whatever it is fed: huge gains,
huge or non-finite measurements (issue 15, item 6)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.controller import CONTROLLERS, REGISTRY, make_controller
from agents.pid import PS_INT, PIDParams
from hydro_env.env import HydroServoEnv
from hydro_env.measurement import M_DYD, M_V, M_Y, M_YD, MEASUREMENT_FIELDS, N_MEAS

BAD_VALUES = (math.nan, math.inf, -math.inf, 1e300, -1e300)


@pytest.fixture(scope="module")
def meas0() -> np.ndarray:
    env = HydroServoEnv("example3")
    env.reset(seed=0)
    for _ in range(50):
        env.step(np.array([0.3]))
    return env.measurement


def _limit(ctrl) -> float:
    return 0.0 if ctrl.config is None else ctrl.config.u_limit


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.parametrize("channel", range(N_MEAS), ids=MEASUREMENT_FIELDS)
def test_a_bad_measurement_channel_gives_a_finite_clipped_command(name, channel, meas0):
    ctrl = make_controller(name, "example3")
    ctrl.reset()
    ctrl(meas0)
    for bad in BAD_VALUES:
        m = meas0.copy()
        m[channel] = bad
        u = ctrl(m)
        assert math.isfinite(u) and abs(u) <= _limit(ctrl), (name, MEASUREMENT_FIELDS[channel], bad, u)
    assert math.isfinite(ctrl(meas0))


# the compiled laws' gains; the MPC's bound is tested in tests/test_mpc.py (its filter averages the
# alternating measurement below, so it is not driven into the limit)
COMPILED = [n for n in CONTROLLERS if n != "zero" and REGISTRY[n].factory is None]


@pytest.mark.parametrize("name", COMPILED)
def test_huge_gains_saturate_at_u_limit(name, meas0):
    big = {"C2": {"k13": 1e300, "k12": 1e300}, "PID": {"kp": 1e300, "ki": 1e300, "kd": 1e300}}.get(
        name, {"k3": 1e300, "k2": 1e300})
    ctrl = make_controller(name, "example3", u_limit=20.0, **big)
    ctrl.reset()
    for k in range(5):
        m = meas0.copy()
        m[M_Y] += (-1) ** k * 1e-3
        u = ctrl(m)
        assert math.isfinite(u) and abs(u) <= 20.0, (name, k, u)


@pytest.mark.parametrize("e,sign", [(1e-3, 1.0), (-1e-3, -1.0)])
def test_pid_with_a_huge_gain_gives_plus_or_minus_u_limit(e, sign):
    ctrl = make_controller("PID", "example3", kp=1e308, ki=0.0, kd=0.0)
    m = np.zeros(N_MEAS)
    m[M_YD] = e
    assert ctrl(m) == sign * 1000.0  # was +-inf before the clip
    ctrl = make_controller("PID", "example3", kp=1e300, ki=0.0, kd=1e300)
    m[M_DYD] = -1e10 * e  # kp e and kd de overflow with opposite signs: inf - inf
    assert math.isfinite(ctrl(m))


def test_pid_command_unchanged_inside_the_limit():
    ctrl = make_controller("PID", "example3", kp=6.0, ki=130.0, kd=1.0)
    m = np.zeros(N_MEAS)
    m[M_YD], m[M_Y], m[M_DYD], m[M_V] = 0.01, 0.002, 0.03, 0.01
    e, de = 0.01 - 0.002, 0.03 - 0.01
    assert ctrl(m) == 6.0 * e + 130.0 * 0.0 + 1.0 * de  # the textbook law, the integral still 0
    assert ctrl.state[PS_INT] == e * ctrl.dt


def test_a_nan_measurement_leaves_the_pid_integral_alone():
    ctrl = make_controller("PID", "example3")
    m = np.zeros(N_MEAS)
    m[M_YD] = 0.01
    ctrl(m)
    before = ctrl.state.copy()
    bad = m.copy()
    bad[M_Y] = math.nan
    assert ctrl(bad) == 0.0
    assert np.array_equal(ctrl.state, before)
    bad = m.copy()
    bad[M_V] = math.nan  # e finite, de not: no command to trust, but the integral may advance
    assert ctrl(bad) == 0.0 and np.all(np.isfinite(ctrl.state))


@pytest.mark.parametrize("value", [0.0, -1.0, math.inf, math.nan, True, "10"])
def test_pid_u_limit_is_validated(value):
    with pytest.raises((TypeError, ValueError), match=r"^u_limit "):
        PIDParams(u_limit=value)


@pytest.mark.parametrize("name", COMPILED)
def test_a_command_beyond_u_limit_is_clipped_to_it(name, meas0):
    """A 1 mV limit, far below what any law asks 5 mm off the reference: the command is +-1 mV."""
    ctrl = make_controller(name, "example3", u_limit=1e-3)
    ctrl.reset()
    for k in range(5):
        m = meas0.copy()
        m[M_Y] = m[M_YD] + (-1) ** k * 5e-3
        assert abs(ctrl(m)) == 1e-3, (name, k)


MODEL_BASED = [n for n in CONTROLLERS if n not in ("zero", "PID")]


@pytest.mark.parametrize("name", MODEL_BASED)
@pytest.mark.parametrize("channel", [M_Y, M_V, M_YD], ids=["y", "v", "yd"])
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_dropout_holds_the_channels_last_finite_value(name, channel, bad, meas0):
    """A sensor dropout (one period with a NaN or inf entry) gives the law that channel's last
    finite value (issue 29, item 12): the command and states are those of a controller fed the
    held measurement, the period is counted in held_periods, and the next finite period continues
    bit for bit as that controller (before: 0 V for the period, or NaN states for good)."""
    seen, unseen = make_controller(name, "example3"), make_controller(name, "example3")
    for c in (seen, unseen):
        c.reset()
        c(meas0)
    dropout, after = meas0.copy(), meas0.copy()
    dropout[channel] = bad
    after[M_Y] += 1e-4  # a later period, with an error the controller acts on
    assert seen(dropout) == unseen(meas0)  # the held value is meas0's
    assert np.array_equal(seen.state, unseen.state)
    assert (seen.held_periods, unseen.held_periods) == (1, 0)
    u_seen, u_unseen = seen(after), unseen(after)
    assert u_seen == u_unseen and math.isfinite(u_seen) and u_seen != 0.0
    assert np.array_equal(seen.state, unseen.state) and np.isfinite(seen.state).all()
    seen.reset()
    assert seen.held_periods == 0


@pytest.mark.parametrize("name", MODEL_BASED)
def test_a_dropout_before_any_finite_value_gives_0_v_and_holds_the_states(name, meas0):
    ctrl = make_controller(name, "example3")
    ctrl.reset()
    fresh = ctrl.state.copy()
    bad = meas0.copy()
    bad[M_V] = math.nan
    assert ctrl(bad) == 0.0 and np.array_equal(ctrl.state, fresh) and ctrl.held_periods == 0
    assert math.isfinite(ctrl(meas0))
