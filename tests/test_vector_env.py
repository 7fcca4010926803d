"""The native vector envs against N single HydroServo-v0 envs, bit for bit (noise on, episode ends)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

import hydro_env  # noqa: F401  (registers HydroServo-v0)
from agents.sb3_vec_env import HydroServoSB3VecEnv
from hydro_env.vector_env import HydroServoVectorEnv

N = 4
# example3 has sensor noise; 0.3 s = 300 steps: envs pushed hard hit a bound first (constraint),
# the others are truncated, and all are auto-reset within the 400 steps.
KW = {"scenario": "example3", "duration": 0.3}
BIAS = np.array([1.0, 0.95, -1.0, 0.0])


def _actions(rng: np.random.Generator) -> np.ndarray:
    return (BIAS + 0.4 * rng.standard_normal(N)).reshape(N, 1).astype(np.float32)


def _assert_same(a, b, where=""):
    if isinstance(a, dict):
        assert set(a) == set(b), (where, sorted(a), sorted(b))
        for key in a:
            _assert_same(a[key], b[key], f"{where}/{key}")
    elif isinstance(a, tuple | list):
        assert type(a) is type(b) and len(a) == len(b), where
        for j, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, f"{where}[{j}]")
    elif isinstance(a, np.ndarray) and a.dtype == object:
        assert isinstance(b, np.ndarray) and b.dtype == object and a.shape == b.shape, where
        for x, y in zip(a, b):
            _assert_same(x, y, where)
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray), where
        assert a.dtype == b.dtype and a.shape == b.shape, (where, a.dtype, b.dtype, a.shape, b.shape)
        assert np.array_equal(a, b), (where, a, b)
    else:
        assert type(a) is type(b) and a == b, (where, a, b)


def _singles(mode: str) -> gym.vector.SyncVectorEnv:
    return gym.vector.SyncVectorEnv([lambda: gym.make("HydroServo-v0", **KW) for _ in range(N)],
                                    autoreset_mode=mode)


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_vector_env_equals_single_envs(mode):
    vec = HydroServoVectorEnv(num_envs=N, autoreset_mode=mode, **KW)
    ref = _singles(mode)
    assert vec.observation_space == ref.observation_space
    assert vec.action_space == ref.action_space
    assert vec.single_observation_space == ref.single_observation_space
    _assert_same(vec.reset(seed=123), ref.reset(seed=123), "reset")
    rng = np.random.default_rng(0)
    ends = {"constraint": 0, "time": 0}
    for k in range(400):
        a = _actions(rng)
        got, want = vec.step(a), ref.step(a)
        _assert_same(got, want, f"step {k}")
        info = got[4].get("final_info", got[4])
        for name in info.get("termination", []):
            if name is not None:
                ends[name] += 1
    assert ends["constraint"] >= 2 and ends["time"] >= 1, ends
    assert vec.observation_space.contains(got[0])


def test_seeds_options_and_mask():
    vec = HydroServoVectorEnv(num_envs=3, **KW)
    obs_int, _ = vec.reset(seed=5)
    obs_list, _ = vec.reset(seed=[5, 6, 7])
    assert np.array_equal(obs_int, obs_list)
    single = gym.make("HydroServo-v0", **KW)
    o1, i1 = single.reset(seed=9, options={"y0": 0.1})
    obs, info = vec.reset(seed=[None, 9, None], options={"y0": 0.1, "reset_mask": np.array([0, 1, 0], bool)})
    assert np.array_equal(obs[1], o1) and info["error"][1] == i1["error"]
    assert info["_t"].tolist() == [False, True, False]
    assert np.array_equal(obs[0], obs_list[0]) and np.array_equal(obs[2], obs_list[2])
    a = np.array([[0.3], [0.3], [0.3]], dtype=np.float32)
    assert np.array_equal(vec.step(a)[0][1], single.step(a[1])[0])


def test_action_validation():
    vec = HydroServoVectorEnv(num_envs=2, **KW)
    with pytest.raises(RuntimeError):
        vec.step(np.zeros((2, 1)))
    vec.reset(seed=0)
    vec.step(np.zeros(2))  # (N,) is accepted as (N, 1)
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((3, 1)))
    with pytest.raises(ValueError, match="NaN"):
        vec.step(np.array([[0.0], [np.nan]]))
    with pytest.raises(TypeError):
        vec.step(np.array([["a"], ["b"]]))
    with pytest.raises(ValueError, match="num_envs"):
        HydroServoVectorEnv(num_envs=0)
    disabled = HydroServoVectorEnv(num_envs=1, autoreset_mode="Disabled", scenario="example3",
                                   duration=0.002)
    disabled.reset(seed=0)
    disabled.step(np.zeros((1, 1)))
    assert disabled.step(np.zeros((1, 1)))[3][0]
    with pytest.raises(RuntimeError, match="autoreset disabled"):
        disabled.step(np.zeros((1, 1)))


def test_sb3_vec_env_equals_dummy_vec_env():
    vec = HydroServoSB3VecEnv(num_envs=N, **KW)
    ref = DummyVecEnv([lambda: gym.make("HydroServo-v0", **KW) for _ in range(N)])
    assert vec.observation_space == ref.observation_space and vec.action_space == ref.action_space
    vec.seed(42)
    ref.seed(42)
    o1, o2 = vec.reset(), ref.reset()
    assert o1.shape == (N, 14) and o1.dtype == np.float32
    _assert_same(o1, o2)
    _assert_same(vec.reset_infos, ref.reset_infos)
    rng = np.random.default_rng(1)
    n_done = 0
    for k in range(400):
        a = _actions(rng)
        got, want = vec.step(a), ref.step(a)
        obs, rew, done, infos = got
        assert obs.shape == (N, 14) and obs.dtype == np.float32
        assert rew.shape == (N,) and rew.dtype == np.float32
        assert done.shape == (N,) and done.dtype == np.bool_
        assert isinstance(infos, list) and len(infos) == N
        _assert_same(got[:3], want[:3], f"step {k}")
        assert len(infos) == len(want[3])
        for i, (x, y) in enumerate(zip(infos, want[3])):
            _assert_same(x, y, f"step {k} env {i}")
        n_done += int(done.sum())
    assert n_done >= 3
    assert vec.get_attr("render_mode") == [None] * N
    assert vec.env_is_wrapped(gym.Wrapper) == [False] * N
    assert len(vec.get_attr("measurement", indices=[1])) == 1
