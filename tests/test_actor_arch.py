"""``actor_net_arch``: the actor's own hidden layers (() = a linear actor) beside the critics'
``net_arch``, on both SAC backends, held by the model and recorded as held."""

from __future__ import annotations

import numpy as np
import pytest

from agents.hyperparams import ResidualSACConfig
from agents.sac import agent_config, config_differences, held_arch, make_agent
from agents.training import make_training_env

SHORT = {"duration": 1.0, "steady_window": (0.5, 1.0)}
pytestmark = pytest.mark.xdist_group("sbx")  # the worker that compiles SBX's jitted functions


@pytest.mark.costly(4)
@pytest.mark.parametrize("algo", ["sb3", "sbx"])
def test_a_linear_actor_is_tanh_of_an_affine_map_of_the_observation(algo):
    """The deterministic action of a linear actor with a random mean layer is tanh(W obs + b),
    computed here from the layer's own weights; the critics keep their hidden layers."""
    cfg = agent_config("sac-residual-ref", overrides={"algo": algo, "actor_net_arch": [],
                                                      "net_arch": [16, 16]})
    env = make_training_env("sac-residual-ref", "example3", cfg, scenario_overrides=SHORT)
    model = make_agent("sac-residual-ref", env, seed=3, config=cfg)
    assert held_arch(model) == ((), (16, 16))
    assert config_differences(model, cfg) == []
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(5, *env.observation_space.shape)).astype(np.float32)
    n = obs.shape[1]
    w, b = rng.normal(size=(n, 1)) * 0.3, rng.normal(size=1) * 0.1
    if algo == "sb3":
        import torch

        mu = model.policy.actor.mu
        assert list(model.policy.actor.latent_pi) == []  # no hidden layer
        with torch.no_grad():
            mu.weight.copy_(torch.tensor(w.T))
            mu.bias.copy_(torch.tensor(b))
        n_critic_layers = sum(1 for m in model.policy.critic.qf0 if isinstance(m, torch.nn.Linear))
    else:
        import jax.numpy as jnp

        state = model.policy.actor_state
        layers = dict(state.params["params"])
        assert sorted(layers) == ["Dense_0", "Dense_1"]  # the mean and the log std only
        layers["Dense_0"] = {"kernel": jnp.asarray(w, dtype=jnp.float32),
                             "bias": jnp.asarray(b, dtype=jnp.float32)}
        model.policy.actor_state = state.replace(params={**state.params, "params": layers})
        n_critic_layers = len(model.policy.qf_state.params["params"]["VmapContinuousCritic_0"])
    assert n_critic_layers == 3  # two hidden layers and the output
    got, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(got[:, 0], np.tanh(obs @ w[:, 0] + b[0]), rtol=1e-5, atol=1e-6)


def test_the_residual_actor_starts_at_the_base_controller():
    """The zeroed mean head of the residual agents holds for a linear actor too: a = 0 exactly."""
    for algo in ("sb3", "sbx"):
        cfg = agent_config("sac-residual-ref", overrides={"algo": algo, "actor_net_arch": []})
        env = make_training_env("sac-residual-ref", "example3", cfg, scenario_overrides=SHORT)
        model = make_agent("sac-residual-ref", env, seed=1, config=cfg)
        obs = np.random.default_rng(1).normal(size=(4, *env.observation_space.shape)).astype(np.float32)
        assert np.all(model.predict(obs, deterministic=True)[0] == 0.0), algo


@pytest.mark.parametrize("bad, error", [("64", TypeError), ([0], ValueError), ([8, -1], ValueError)])
def test_bad_actor_layers_are_refused_by_name(bad, error):
    with pytest.raises(error, match="actor_net_arch"):
        ResidualSACConfig(actor_net_arch=bad)
