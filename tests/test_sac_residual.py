"""ResidualSAC's documented departures from SB3's SAC (warm-up noise, actor delay) and a resumed run's
replay buffer, row by row."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agents.sac import agent_config, make_agent
from agents.training import make_training_env, train

SHORT = {"duration": 1.0, "steady_window": (0.5, 1.0)}  # 100 agent steps per episode
FAST = {"learning_starts": 200, "actor_delay": 100, "warmup_noise": 0.1, "batch_size": 32,
        "buffer_size": 2_000}


def _params(module: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


def _same(a: list[torch.Tensor], b: list[torch.Tensor]) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a, b))


def test_warmup_acts_with_small_gaussian_residuals_then_the_actor_waits():
    env = make_training_env("sac-residual", "example3", scenario_overrides=SHORT)
    model = make_agent("sac-residual", env, seed=0, config=agent_config("sac-residual", overrides=FAST))
    actor0, critic0 = _params(model.actor), _params(model.critic)
    model.learn(200)  # warm-up only
    a = model.replay_buffer.actions[:200, 0, 0]
    # N(0, 0.1) around C1, not SB3's uniform actions on [-1, 1] (std 0.58)
    assert 0.07 < a.std() < 0.13 and abs(a.mean()) < 0.03 and np.abs(a).max() < 0.5
    assert _same(actor0, _params(model.actor))
    # the actor delay: the critic learns, the actor not. (SB3 trains once per step from step 201 on;
    # the actor's first update comes at num_timesteps = learning_starts + actor_delay = 300, so it is
    # frozen for actor_delay - 1 = 99 gradient steps)
    model.learn(99, reset_num_timesteps=False)
    assert not _same(critic0, _params(model.critic))
    assert _same(actor0, _params(model.actor))
    model.learn(1, reset_num_timesteps=False)
    assert not _same(actor0, _params(model.actor))


def _rows(model, n):
    b = model.replay_buffer
    return [np.array(x[:n]) for x in (b.observations, b.actions, b.rewards, b.next_observations, b.dones)]


@pytest.mark.costly(4)
def test_resumed_buffer_holds_the_interrupted_runs_transitions(tmp_path):
    """Resume after 150 of 300 steps: rows 0-149 are the uninterrupted run's, bit for bit; rows
    150-299 are new transitions chained to them (next obs = the following obs within an episode)."""
    cfg = agent_config("sac-residual-ref", overrides={**FAST, "learning_starts": 100, "actor_delay": 0})
    kw = {"checkpoint_every": 150, "progress_bar": False, "scenario_overrides": SHORT, "config": cfg}
    whole = train("sac-residual-ref", "example3", 300, 3, tmp_path / "whole", **kw)
    train("sac-residual-ref", "example3", 300, 3, tmp_path / "cut", stop_at=150, **kw)
    resumed = train("sac-residual-ref", "example3", 300, 3, tmp_path / "cut", resume=True, **kw)
    assert resumed.replay_buffer.size() == 300
    for x, y in zip(_rows(whole, 150), _rows(resumed, 150)):
        assert np.array_equal(x, y)
    obs, act, rew, nxt, done = _rows(resumed, 300)
    assert np.all(np.isfinite(obs[150:])) and np.all(rew[150:] != 0.0)
    assert np.abs(act[150:]).max() > 0.0
    for i in range(150, 299):
        if not done[i, 0]:
            assert np.array_equal(nxt[i], obs[i + 1]), i


def test_loading_for_another_observation_layout_fails_naming_it(tmp_path):
    """A run recorded for another observation shape (an older layout) is refused, naming the field;
    an edited config.json is refused naming the file."""
    import dataclasses
    import json

    import pytest

    from agents.training import RunConfig, check_compatible, load_agent

    out = tmp_path / "run"
    cfg = agent_config("sac-residual", overrides={**FAST, "learning_starts": 50, "actor_delay": 0})
    train("sac-residual", "example3", 60, 0, out, checkpoint_every=0, progress_bar=False,
          scenario_overrides=SHORT, config=cfg)
    env = make_training_env("sac-residual", "example3")
    load_agent(out, env, "example3")  # the matching layout loads
    run = RunConfig.read(out / "config.json")
    check_compatible(run, env, "example3")
    older = dataclasses.replace(run, observation_shape=(run.observation_shape[0] + 2,))
    with pytest.raises(ValueError, match=r"observation_shape = \(20,\).*observation_shape = \(18,\)"):
        check_compatible(older, env, "example3")
    saved = json.loads((out / "config.json").read_text())
    saved["observation_shape"] = [20]
    (out / "config.json").write_text(json.dumps(saved))
    with pytest.raises(ValueError, match="config.json"):
        load_agent(out, env, "example3")
