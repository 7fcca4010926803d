"""The SBX (JAX) backend, ``algo="sbx"``: the residual departures as on torch (zero mean head, so the
untrained agent is C1 bit for bit; warm-up noise; the actor's delay), the saved configuration,
checkpoints with their replay buffer and resume, and refusing a model of the other backend."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

jax = pytest.importorskip("jax", reason="the SBX backend is the extra [jax]: pip install -e '.[jax]'")
pytest.importorskip("sbx")

from agents.controller import make_controller  # noqa: E402
from agents.rollout import L_E, L_U, rollout  # noqa: E402
from agents.sac import agent_config, make_agent, saved_backend  # noqa: E402
from agents.training import RunConfig, RunFileError, load_run, make_training_env, train  # noqa: E402

SHORT = {"duration": 1.0, "steady_window": (0.5, 1.0)}  # 100 agent steps per episode
FAST = {"learning_starts": 200, "actor_delay": 100, "warmup_noise": 0.1, "batch_size": 32,
        "buffer_size": 2_000, "algo": "sbx"}

pytestmark = pytest.mark.xdist_group("sbx")  # one worker compiles SBX's jitted functions once


def _leaves(tree) -> list[np.ndarray]:
    return [np.array(x) for x in jax.tree_util.tree_leaves(tree)]


def _same(a: list[np.ndarray], b: list[np.ndarray]) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize("agent", ["sac-residual", "sac-residual-ref"])
def test_untrained_sbx_agent_reproduces_c1_exactly(agent):
    env = make_training_env(agent, "example3", agent_config(agent, overrides={"algo": "sbx"}),
                            scenario_overrides=SHORT)
    model = make_agent(agent, env, seed=0, config=agent_config(agent, overrides={"algo": "sbx"}))
    assert type(model).__name__ == "ResidualSBX"
    obs, _ = env.reset(seed=5)
    es, us = [], []
    while True:
        a = model.predict(obs, deterministic=True)[0]
        assert a.shape == (1,) and a[0] == 0.0
        obs, _, terminated, truncated, _ = env.step(a)
        es.append(env.last_block[:, 0].copy())
        us.append(env.last_block[:, 1].copy())
        if terminated or truncated:
            break
    sc = env.base_env.scenario
    tr = rollout(make_controller("C1", sc), sc, seed=5)
    assert np.array_equal(np.concatenate(es), tr[L_E][1:])
    assert np.array_equal(np.concatenate(us), tr[L_U][:-1])
    # the stochastic policy is not degenerate: only the mean head is zero, not the log std
    samples = np.array([model.predict(obs, deterministic=False)[0][0] for _ in range(20)])
    assert samples.std() > 0.05


@pytest.mark.costly(3)
def test_sbx_warmup_is_gaussian_around_c1_then_the_actor_waits():
    cfg = agent_config("sac-residual", overrides=FAST)
    env = make_training_env("sac-residual", "example3", cfg, scenario_overrides=SHORT)
    model = make_agent("sac-residual", env, seed=0, config=cfg)
    actor0, critic0 = _leaves(model.policy.actor_state.params), _leaves(model.policy.qf_state.params)
    model.learn(200)  # warm-up only
    a = model.replay_buffer.actions[:200, 0, 0]
    assert 0.07 < a.std() < 0.13 and abs(a.mean()) < 0.03 and np.abs(a).max() < 0.5
    assert _same(actor0, _leaves(model.policy.actor_state.params))
    # as on torch: updates from step 201 on, the actor's first at num_timesteps = 300
    model.learn(99, reset_num_timesteps=False)
    assert not _same(critic0, _leaves(model.policy.qf_state.params))
    assert _same(actor0, _leaves(model.policy.actor_state.params))
    model.learn(1, reset_num_timesteps=False)
    assert not _same(actor0, _leaves(model.policy.actor_state.params))


@pytest.mark.costly(8)
def test_sbx_run_records_its_backend_resumes_with_its_buffer_and_is_refused_by_torch(tmp_path):
    cfg = agent_config("sac-residual-ref", overrides={**FAST, "learning_starts": 100, "actor_delay": 0})
    kw = {"checkpoint_every": 150, "progress_bar": False, "scenario_overrides": SHORT, "config": cfg}
    whole = train("sac-residual-ref", "example3", 300, 3, tmp_path / "whole", **kw)
    train("sac-residual-ref", "example3", 300, 3, tmp_path / "cut", stop_at=150, **kw)
    resumed = train("sac-residual-ref", "example3", 300, 3, tmp_path / "cut", resume=True, **kw)
    # the buffer's first 150 rows are the uninterrupted run's, bit for bit
    b1, b2 = whole.replay_buffer, resumed.replay_buffer
    assert b2.size() == 300
    for name in ("observations", "actions", "rewards", "next_observations", "dones"):
        assert np.array_equal(getattr(b1, name)[:150], getattr(b2, name)[:150]), name
    assert np.abs(b2.actions[150:300]).max() > 0.0

    run = tmp_path / "whole"
    rec = json.loads((run / "config.json").read_text())
    assert rec["hyperparameters"]["algo"] == "sbx"
    assert saved_backend(run / "model.zip") == "sbx"
    model, config = load_run(run)
    assert config.hyperparameters.algo == "sbx" and type(model).__name__ == "ResidualSBX"
    obs = np.zeros(model.observation_space.shape, dtype=np.float32)
    assert np.array_equal(model.predict(obs, deterministic=True)[0],
                          whole.predict(obs, deterministic=True)[0])

    # a torch model put in place of the JAX one is refused, naming both backends
    torch_run = tmp_path / "torch"
    train("sac-residual-ref", "example3", 120, 3, torch_run, checkpoint_every=0, progress_bar=False,
          scenario_overrides=SHORT, config=cfg.replace(algo="sb3"))
    assert saved_backend(torch_run / "model.zip") == "sb3"
    shutil.copy(torch_run / "model.zip", run / "model.zip")
    with pytest.raises(RunFileError, match=r"algo = 'sb3'.*algo = 'sbx'"):
        load_run(run)
    # and the two runs differ in identity: resuming one with the other's backend is refused
    assert RunConfig.read(run / "config.json").identity() != RunConfig.read(
        torch_run / "config.json").identity()


@pytest.mark.costly(3)
def test_pure_sac_on_sbx_holds_its_configuration(tmp_path):
    from agents.sac import config_differences, model_backend

    cfg = agent_config("sac", overrides={"algo": "sbx", "learning_starts": 50, "batch_size": 16,
                                         "net_arch": [32, 32], "gamma": 0.95})
    env = make_training_env("sac", "example3", cfg, scenario_overrides=SHORT)
    model = make_agent("sac", env, seed=1, config=cfg)
    assert type(model).__name__ == "PlainSBX" and model_backend(model) == "sbx"
    assert config_differences(model, cfg.replace(target_entropy=-1.0)) == []
    assert config_differences(model, cfg.replace(target_entropy=-1.0, gamma=0.9)) == [
        "gamma: 0.9 in the configuration, 0.95 held by the model"]


def test_one_call_sampling_draws_sbxs_own_actions_and_keys():
    from sbx.sac.policies import SACPolicy

    cfg = agent_config("sac", overrides={"algo": "sbx"})
    env = make_training_env("sac", "example3", cfg, scenario_overrides=SHORT)
    policy = make_agent("sac", env, seed=2, config=cfg).policy
    obs = np.random.default_rng(0).normal(size=(1, *env.observation_space.shape)).astype(np.float32)
    key0 = policy.key
    ours = [np.array(policy._predict(obs)) for _ in range(3)]
    key_ours = np.array(policy.key)
    policy.key = key0
    sbxs = [np.array(SACPolicy._predict(policy, obs)) for _ in range(3)]  # SBX's eager split, then sample
    assert all(np.array_equal(a, b) for a, b in zip(ours, sbxs, strict=True))
    assert np.array_equal(key_ours, np.array(policy.key))
    assert len({float(a[0, 0]) for a in ours}) == 3  # a new key each call


@pytest.mark.costly(5)
def test_bench_sbx_section_runs_on_a_small_budget():
    """The bench's sbx figures on a budget of seconds (a smoke run: the numbers are noise, but each
    figure exists, is finite and comes from the mode it names)."""
    import dataclasses

    from experiments.bench.common import TINY
    from experiments.bench.sbx import bench_sbx

    assert bench_sbx(TINY)["sac_sbx_speedup"] is None  # the tiny budget leaves it out, with a note
    # one update per step only (the ten-update mode is the same code with other settings)
    budget = dataclasses.replace(TINY, sbx_timesteps=20, sbx_repeats=3, sbx_warm_steps=10,
                                 sbx_multi_step=False)
    r = bench_sbx(budget)
    assert np.isfinite(r["sac_sbx_speedup"]) and r["sac_sbx_speedup"] > 0
    assert r["sbx_jit_compile_s"] > 0 and r["sbx"]["train_freq"] == 1
    walls = r["sbx"]["walls_s"]
    assert len(walls["sbx"]) == len(walls["sb3"]) == 3
    # the figure is the median of the paired repeats' ratios, not a ratio of medians
    ratios = sorted(b / x for b, x in zip(walls["sb3"], walls["sbx"], strict=True))
    assert r["sac_sbx_speedup"] == ratios[1] and r["sbx"]["pair_ratio_range"] == [ratios[0], ratios[2]]
    assert r["sbx"]["steps_per_s"]["sbx"] == pytest.approx(20 / sorted(walls["sbx"])[1])
    assert "sbx_multi_step" not in r


def test_saved_backend_tells_a_missing_file_from_a_damaged_one(tmp_path):
    with pytest.raises(FileNotFoundError):
        saved_backend(tmp_path / "none.zip")
    (tmp_path / "bad.zip").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a saved model"):
        saved_backend(tmp_path / "bad.zip")
