"""Gymnasium's and Stable-Baselines3's environment checkers pass without a single warning."""

from __future__ import annotations

import gc
import warnings

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import hydro_env  # noqa: F401
from hydro_env.scenarios import SCENARIOS


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_gymnasium_checker(name):
    env = gym.make("HydroServo-v0", scenario=name)
    gc.collect()  # an earlier test's leaked file would otherwise warn in here, when collected
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize("name", ["example1", "example3", "mismatch_valve"])
def test_sb3_checker(name):
    env = gym.make("HydroServo-v0", scenario=name)
    gc.collect()  # an earlier test's leaked file would otherwise warn in here, when collected
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env, warn=True)
    assert [str(w.message) for w in caught] == []


def test_gymnasium_checker_with_rendering():
    env = gym.make("HydroServo-v0", scenario="example3", render_mode="rgb_array", duration=0.05)
    gc.collect()  # an earlier test's leaked file would otherwise warn in here, when collected
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
