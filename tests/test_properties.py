"""Property-based tests: random physical parameters, states and action sequences keep the invariants."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hydro_env  # noqa: F401
from hydro_env.core import new_work
from hydro_env.disturbance import Disturbance
from hydro_env.dynamics import STATUS_OK, advance_period
from hydro_env.env import HydroServoEnv
from hydro_env.params import PlantParams
from hydro_env.reference import SineReference
from hydro_env.scenario import Scenario, sine_bounds
from hydro_env.scenarios import PAPER_DISTURBANCE

SETTINGS = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def plant_params(draw) -> PlantParams:
    """Any PlantParams within its validated ranges, over a few decades around the paper's values."""
    log = lambda lo, hi: 10.0 ** draw(st.floats(math.log10(lo), math.log10(hi)))  # noqa: E731
    area = log(2e-5, 2e-3)
    v01, v02 = log(1e-4, 1e-2), log(1e-4, 1e-2)
    pr = draw(st.sampled_from([0.0, 1e5, 2e6]))
    ps = pr + log(1e6, 3e7)
    stroke = draw(st.floats(0.05, 1.0)) * 0.99 * min(v01, v02) / area
    coulomb = draw(st.sampled_from([0.0, 20.0, 200.0]))
    return PlantParams(
        area=area, mass=log(1.0, 2000.0), bulk_modulus=log(1e7, 2e9), damping=draw(st.floats(0.0, 2000.0)),
        leakage=draw(st.sampled_from([0.0, 1e-13, 7e-12, 1e-10])), flow_gain=log(1e-9, 2e-7),
        v01=v01, v02=v02, supply_pressure=ps, return_pressure=pr, stroke=stroke,
        valve_bandwidth_hz=draw(st.sampled_from([0.0, 0.5, 30.0, 300.0, 3000.0])),
        coulomb_force=coulomb, stribeck_force=coulomb * draw(st.sampled_from([0.0, 1.0, 1.5])),
        stribeck_velocity=log(1e-4, 0.1), viscous_friction=draw(st.floats(0.0, 500.0)),
        friction_velocity=log(1e-5, 1e-2))


extreme = st.sampled_from([-1e6, -1000.0, -10.0, -1e-12, 0.0, 1e-12, 10.0, 1000.0, 1e6])
commands = st.lists(st.one_of(st.floats(-1000.0, 1000.0), extreme), min_size=1, max_size=30)


@SETTINGS
@given(pp=plant_params(), u_seq=commands, data=st.data())
def test_random_plant_and_commands_keep_state_physical(pp, u_seq, data):
    """Pressures in [Pr, Ps], |y| <= stroke (chamber volumes > 0), finite state, whatever the command."""
    p = pp.to_array()
    pr, ps = pp.return_pressure, pp.supply_pressure
    y0 = data.draw(st.floats(-1.0, 1.0)) * pp.stroke
    v0 = data.draw(st.floats(-10.0, 10.0))
    p10, p20 = (data.draw(st.floats(pr, ps)) for _ in range(2))
    x = np.array([y0, v0, p10, p20, 0.0])
    dist = data.draw(st.sampled_from([Disturbance(), PAPER_DISTURBANCE]))
    work = new_work()
    k = 0
    for u in u_seq:
        for _ in range(5):  # each command held 5 periods of 1 ms
            status = advance_period(k * 1e-3, x, u, 10, 1e-4, p, dist.to_array(), work)
            k += 1
            assert np.all(np.isfinite(x))
            assert pr <= x[2] <= ps and pr <= x[3] <= ps
            assert abs(x[0]) <= pp.stroke
            assert pp.v01 + pp.area * x[0] > 0.0 and pp.v02 - pp.area * x[0] > 0.0
            if status != STATUS_OK:  # a numerical failure leaves the last finite state, then stop
                return


@SETTINGS
@given(pp=plant_params(), actions=st.lists(st.one_of(st.floats(-1.0, 1.0), st.sampled_from(
    [-1e6, -1.0, 0.0, 1.0, 1e6])), min_size=1, max_size=60), seed=st.integers(0, 2**31 - 1))
def test_random_plant_env_observations_in_space(pp, actions, seed):
    """An environment built on random physical parameters gives finite observations inside the space."""
    s = pp.stroke
    sc = Scenario(name="random", reference=SineReference(0.2 * s, math.pi),
                  bounds=sine_bounds((0.6 * s, 0.2 * s, 0.5 * math.pi), (0.6 * s, 0.2 * s, math.pi)),
                  plant=pp, disturbance=PAPER_DISTURBANCE, duration=0.05, steady_window=(0.0, 0.05),
                  noise=hydro_env.scenarios.EXAMPLE3_NOISE)
    env = HydroServoEnv(sc)
    obs, _ = env.reset(seed=seed)
    assert env.observation_space.contains(obs)
    for a in actions:
        obs, reward, terminated, truncated, info = env.step([a])
        assert env.observation_space.contains(obs) and np.all(np.isfinite(obs))
        assert math.isfinite(reward)
        assert all(math.isfinite(v) for v in (info["error"], info["u"], info["t"], info["margin"]))
        x = env.true_state
        assert pp.return_pressure <= x[2] <= pp.supply_pressure
        assert pp.return_pressure <= x[3] <= pp.supply_pressure
        if terminated or truncated:
            obs, _ = env.reset(seed=seed)


fuzz_actions = st.lists(
    st.one_of(st.floats(-2.0, 2.0), st.sampled_from([-1e300, -1e6, -1.0, 1.0, 1e6, 1e300])),
    min_size=50, max_size=300)


@settings(max_examples=25, deadline=None)
@given(name=st.sampled_from(["example3", "mismatch_valve"]), actions=fuzz_actions,
       hold=st.integers(1, 50), seed=st.integers(0, 2**31 - 1))
def test_fuzz_named_scenarios(name, actions, hold, seed):
    """CI-sized fuzz: random and extreme actions, each held `hold` steps; nothing non-finite appears."""
    env = gym.make("HydroServo-v0", scenario=name, duration=0.3)
    obs, _ = env.reset(seed=seed)
    n = 0
    for a in actions:
        for _ in range(hold):
            obs, reward, terminated, truncated, info = env.step(np.array([a]))
            n += 1
            assert env.observation_space.contains(obs) and np.all(np.isfinite(obs))
            assert math.isfinite(reward)
            assert all(math.isfinite(v) for k, v in info.items() if isinstance(v, float)), info
            assert info.get("termination") in (None, "constraint", "time")  # never "numerical"
            if terminated or truncated:
                obs, _ = env.reset()
            if n >= 600:
                return
