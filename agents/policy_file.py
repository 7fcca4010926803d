"""Slim policy files: a trained SAC agent's deterministic policy without the rest of its checkpoint.

A full SB3/SBX checkpoint (``model.zip``) holds the actor, both critics and their targets, the
optimizers' states and the entropy coefficient: what training needs to continue. Evaluation needs
only the actor. :func:`write_policy` keeps that much in an ``.npz`` file (numpy's zip of ``.npy``
arrays, read with ``allow_pickle=False``: no code is unpickled), next to where the full model is,
named by :func:`slim_name` (``model.zip`` -> ``policy.npz``, ``selected_model.zip`` ->
``selected_policy.npz``, ``snapshots/model_<step>.zip`` -> ``snapshots/policy_<step>.npz``).
:func:`read_policy` rebuilds the actor in the framework that trained it (torch for ``sb3``, JAX for
``sbx``: the same layers and the same compiled call, so the deterministic actions are the full
model's bit for bit; a numpy pass would round the matrix products differently).

The file's entries (format 1):

- ``meta``: one JSON string (a 0-d unicode array) with ``format`` (1), ``backend`` ("sb3" or
  "sbx"), ``actor`` (the class rebuilt: SB3's ``Actor`` or SBX's ``SquashedGaussianActor``),
  ``net_arch`` (the actor's hidden layers), ``activation`` ("relu", the only one supported),
  ``squash_output`` (true: a = tanh(mean), then clipped to [-1, 1] and mapped onto the action
  space's bounds as SB3's ``unscale_action`` does), ``deterministic_only`` (true),
  ``observation_shape``, ``observation_dtype``, ``action_shape``, ``action_dtype``,
  ``observation_fields`` (the run's observation layout as its ``config.json`` records it), ``num_timesteps``,
  ``seed``, ``run_identity`` (the run's config hash and seed recorded in the model, or null) and
  ``source`` (the full model's file name and SHA-256, or null);
- ``space/observation_low``, ``space/observation_high``, ``space/action_low``,
  ``space/action_high``: the spaces' bounds, in their dtypes;
- ``actor/<name>``: the actor's weights, float32 as trained. ``sb3``: the torch ``state_dict`` of
  the actor (``latent_pi.<i>.weight``/``bias``, ``mu.*``, ``log_std.*``); ``sbx``: the flax
  parameters flattened with ``/`` (``params/Dense_<i>/kernel``/``bias``; the last two layers are
  the mean and the log std).

The zip members are written in a fixed order with a fixed date, so that the same model gives the
same bytes. A damaged or incomplete file raises :class:`PolicyFileError` naming the file.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from pathlib import Path, PurePosixPath
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.sac.policies import Actor

from hydro_env.atomic import atomic_write

POLICY_FORMAT = 1
META = "meta"
ACTOR_PREFIX = "actor/"
SPACE_KEYS = ("space/observation_low", "space/observation_high", "space/action_low", "space/action_high")
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # a fixed member date: the same model writes the same bytes


class PolicyFileError(ValueError):
    """A slim policy file that cannot be used; the message names the file and what is wrong."""


def slim_name(model_file: str) -> str:
    """The slim policy's name for a full model's name inside a run folder: ``model`` becomes
    ``policy`` in the file's name and ``.zip`` becomes ``.npz`` (its folder stays)."""
    p = PurePosixPath(model_file)
    if p.suffix != ".zip":
        raise ValueError(f"model_file = {model_file!r}: a full model's name ends in .zip")
    return str(p.with_name(p.stem.replace("model", "policy") + ".npz"))


def sha256_file(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _backend(model: BaseAlgorithm) -> str:
    # as agents.sac.model_backend (read from the class's ancestry, without importing SBX)
    return "sbx" if any(c.__module__.startswith("sbx.") for c in type(model).__mro__) else "sb3"


def _flatten(tree: dict[str, Any], prefix: str = "") -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for k, v in tree.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}/"))
        else:
            out[f"{prefix}{k}"] = np.asarray(v)
    return out


def _unflatten(flat: dict[str, np.ndarray]) -> dict[str, Any]:
    tree: dict[str, Any] = {}
    for key, v in flat.items():
        *path, leaf = key.split("/")
        node = tree
        for name in path:
            node = node.setdefault(name, {})
        node[leaf] = v
    return tree


def _actor_weights(model: BaseAlgorithm, backend: str) -> tuple[str, list[int], dict[str, np.ndarray]]:
    """(actor class, hidden layers, weights) of ``model``; refuses what read_policy cannot rebuild."""
    policy = model.policy
    if getattr(policy, "use_sde", False):
        raise ValueError("a policy with gSDE is not supported by the slim format")
    if backend == "sbx":
        from sbx.common.policies import SquashedGaussianActor

        if type(policy.actor) is not SquashedGaussianActor:
            raise ValueError(f"SBX actor {type(policy.actor).__name__} is not supported "
                             "(SquashedGaussianActor only)")
        if policy.activation_fn.__name__ != "relu":
            raise ValueError(f"activation {policy.activation_fn.__name__} is not supported (relu)")
        weights = _flatten(dict(policy.actor_state.params))
        return "SquashedGaussianActor", [int(n) for n in policy.actor.net_arch], weights
    kwargs = policy.actor_kwargs
    if kwargs["activation_fn"] is not torch.nn.ReLU:
        raise ValueError(f"activation {kwargs['activation_fn'].__name__} is not supported (ReLU)")
    if not isinstance(policy.actor.features_extractor, FlattenExtractor):
        raise ValueError("the slim format supports SB3's FlattenExtractor only")
    weights = {k: v.detach().cpu().numpy() for k, v in policy.actor.state_dict().items()}
    return "Actor", [int(n) for n in kwargs["net_arch"]], weights


def policy_arrays(model: BaseAlgorithm, observation_fields: tuple[str, ...] | list[str],
                  source: str | os.PathLike | None = None) -> dict[str, np.ndarray]:
    """The entries of ``model``'s slim policy file (module doc); ``source``: the full model's file,
    whose name and SHA-256 are recorded."""
    backend = _backend(model)
    actor, net_arch, weights = _actor_weights(model, backend)
    obs, act = model.observation_space, model.action_space
    if not isinstance(obs, gym.spaces.Box) or not isinstance(act, gym.spaces.Box):
        raise ValueError("the slim format holds Box observation and action spaces only")
    if len(observation_fields) != int(np.prod(obs.shape)):
        raise ValueError(f"observation_fields: {len(observation_fields)} names for an observation of "
                         f"shape {obs.shape}")
    ident = getattr(model, "run_identity", None)
    meta = {"format": POLICY_FORMAT, "backend": backend, "actor": actor, "net_arch": net_arch,
            "activation": "relu", "squash_output": True, "deterministic_only": True,
            "observation_shape": list(obs.shape), "observation_dtype": str(obs.dtype),
            "action_shape": list(act.shape), "action_dtype": str(act.dtype),
            "observation_fields": list(observation_fields), "num_timesteps": int(model.num_timesteps),
            "seed": None if model.seed is None else int(model.seed),
            "run_identity": None if ident is None else dict(ident),
            "source": None if source is None else {"file": Path(source).name,
                                                   "sha256": sha256_file(source)}}
    out = {META: np.array(json.dumps(meta, sort_keys=True, allow_nan=False))}
    out.update(zip(SPACE_KEYS, (obs.low, obs.high, act.low, act.high)))
    out.update({ACTOR_PREFIX + k: v for k, v in sorted(weights.items())})
    return out


def write_arrays(path: str | os.PathLike, arrays: dict[str, np.ndarray]) -> None:
    """An ``.npz`` of ``arrays`` (what ``np.savez_compressed`` writes, with fixed member dates),
    written atomically."""
    def write(tmp: str) -> None:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            for name, value in arrays.items():
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.asarray(value), allow_pickle=False)
                info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                z.writestr(info, buf.getvalue())

    atomic_write(Path(path), write)


def write_policy(model: BaseAlgorithm, path: str | os.PathLike,
                 observation_fields: tuple[str, ...] | list[str],
                 source: str | os.PathLike | None = None) -> None:
    """Write ``model``'s slim policy to ``path`` (atomically: complete or absent)."""
    write_arrays(path, policy_arrays(model, observation_fields, source))


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def read_arrays(path: str | os.PathLike) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(meta, every array) of a slim policy file, every entry read (so that a damaged member is
    found here). Raises FileNotFoundError or PolicyFileError."""
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise FileNotFoundError(f"{p} does not exist") from None
    except Exception as e:  # BadZipFile, a CRC error, a truncated member, pickled content
        raise PolicyFileError(f"{p}: damaged policy file ({_one_line(e)})") from None
    if META not in arrays:
        raise PolicyFileError(f"{p}: not a policy file (no {META!r} entry)")
    try:
        meta = json.loads(str(arrays.pop(META)))
    except (json.JSONDecodeError, TypeError) as e:
        raise PolicyFileError(f"{p}: damaged policy file, its meta is not JSON ({_one_line(e)})") from None
    if not isinstance(meta, dict) or meta.get("format") != POLICY_FORMAT:
        got = meta.get("format") if isinstance(meta, dict) else meta
        raise PolicyFileError(f"{p}: format = {got!r} is not one of the known formats [{POLICY_FORMAT}]")
    missing = [k for k in ("backend", "net_arch", "observation_shape", "action_shape", "observation_fields",
                           "num_timesteps") if k not in meta] + [k for k in SPACE_KEYS if k not in arrays]
    if missing:
        raise PolicyFileError(f"{p}: damaged policy file, the entries {missing} are missing")
    if meta["backend"] not in ("sb3", "sbx"):
        raise PolicyFileError(f"{p}: backend = {meta['backend']!r} is not one of ['sb3', 'sbx']")
    return meta, arrays


class SlimTorchPolicy(BasePolicy):
    """SB3's SAC actor rebuilt from a slim file; ``predict`` is SB3's own (the same post-processing)."""

    def __init__(self, observation_space: gym.spaces.Box, action_space: gym.spaces.Box, actor: Actor) -> None:
        super().__init__(observation_space, action_space, squash_output=True)
        self.actor = actor

    def _predict(self, observation: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        if not deterministic:
            raise ValueError("a slim policy acts deterministically only (deterministic=True)")
        return self.actor(observation, deterministic)

    def forward(self, obs: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        return self._predict(obs, deterministic=deterministic)


def _torch_policy(meta: dict[str, Any], weights: dict[str, np.ndarray], obs: gym.spaces.Box,
                  act: gym.spaces.Box) -> BasePolicy:
    extractor = FlattenExtractor(obs)
    actor = Actor(obs, act, net_arch=list(meta["net_arch"]), features_extractor=extractor,
                  features_dim=extractor.features_dim, activation_fn=torch.nn.ReLU)
    actor.load_state_dict({k: torch.as_tensor(v) for k, v in weights.items()}, strict=True)
    policy = SlimTorchPolicy(obs, act, actor)
    policy.set_training_mode(False)
    return policy


def _jax_policy(meta: dict[str, Any], weights: dict[str, np.ndarray], obs: gym.spaces.Box,
                act: gym.spaces.Box) -> BasePolicy:
    # agents.sbx_sac first: it sets XLA's threads as the training's process had them
    import agents.sbx_sac  # noqa: F401, I001
    import jax.numpy as jnp
    import optax
    from flax.training.train_state import TrainState
    from sbx.common.policies import BaseJaxPolicy, SquashedGaussianActor

    class SlimJaxPolicy(BaseJaxPolicy):
        """SBX's SAC actor rebuilt from a slim file; ``predict`` and the compiled ``select_action``
        are SBX's own."""

        actor_state: Any

        def _predict(self, observation: np.ndarray, deterministic: bool = False) -> Any:
            if not deterministic:
                raise ValueError("a slim policy acts deterministically only (deterministic=True)")
            return BaseJaxPolicy.select_action(self.actor_state, observation)

    actor = SquashedGaussianActor(net_arch=list(meta["net_arch"]), action_dim=int(np.prod(act.shape)))
    params = _unflatten({k: jnp.asarray(v) for k, v in weights.items()})
    policy = SlimJaxPolicy(obs, act, squash_output=True)
    policy.actor = actor
    policy.actor_state = TrainState.create(apply_fn=actor.apply, params=params, tx=optax.set_to_zero())
    return policy


class SlimModel:
    """What evaluation uses of a trained model, rebuilt from a slim policy file: ``predict``
    (deterministic only), ``policy``, the spaces, ``num_timesteps``, ``seed`` and ``run_identity``.
    It cannot train: continuing a run needs the full checkpoint."""

    def __init__(self, path: Path, meta: dict[str, Any], policy: BasePolicy) -> None:
        self.path = path
        self.meta = meta
        self.policy = policy
        self.observation_space = policy.observation_space
        self.action_space = policy.action_space
        self.num_timesteps = int(meta["num_timesteps"])
        self.seed = meta.get("seed")
        self.run_identity = meta.get("run_identity")
        self.backend = str(meta["backend"])

    @property
    def observation_fields(self) -> tuple[str, ...]:
        return tuple(self.meta["observation_fields"])

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = False) -> tuple[np.ndarray, Any]:
        if not deterministic:
            raise ValueError(f"{self.path}: a slim policy acts deterministically only (deterministic=True)")
        return self.policy.predict(observation, state, episode_start, deterministic=True)


def read_policy(path: str | os.PathLike) -> SlimModel:
    """The model of a slim policy file (module doc). Raises FileNotFoundError, PolicyFileError (a
    damaged or unknown file, naming it), or ImportError for an SBX policy without SBX installed."""
    p = Path(path)
    meta, arrays = read_arrays(p)
    weights = {k[len(ACTOR_PREFIX):]: v for k, v in arrays.items() if k.startswith(ACTOR_PREFIX)}
    try:
        obs_low, obs_high, act_low, act_high = (arrays[k] for k in SPACE_KEYS)
        obs = gym.spaces.Box(obs_low, obs_high, tuple(meta["observation_shape"]),
                             np.dtype(meta["observation_dtype"]))
        act = gym.spaces.Box(act_low, act_high, tuple(meta["action_shape"]), np.dtype(meta["action_dtype"]))
        if len(meta["observation_fields"]) != int(np.prod(obs.shape)):
            raise ValueError(f"{len(meta['observation_fields'])} observation fields for shape {obs.shape}")
        build = _jax_policy if meta["backend"] == "sbx" else _torch_policy
        policy = build(meta, weights, obs, act)
        policy.predict(np.zeros(obs.shape, obs.dtype), deterministic=True)  # flax checks shapes on a call
    except ImportError:
        raise
    except Exception as e:  # wrong shapes, missing or extra layers, bad dtypes
        raise PolicyFileError(f"{p}: damaged policy file, the actor cannot be rebuilt "
                              f"({_one_line(e)})") from None
    return SlimModel(p, meta, policy)
