"""A native vectorised HydroServo: N plants of one scenario stepped in one compiled call per step.

:class:`HydroServoVectorEnv` is a ``gymnasium.vector.VectorEnv`` with the spaces, rewards,
terminations, truncations and infos of ``gymnasium.vector.SyncVectorEnv`` over N
``gym.make("HydroServo-v0")`` environments, bit for bit: each sub-environment has its own
``numpy.random.Generator`` seeded as gymnasium seeds a single environment (``reset(seed=s)``), and
draws from it exactly what the single environment draws (four standard normals at reset and four per
step, only when the scenario is noisy). The plant arithmetic is the single environment's own kernel,
:func:`hydro_env.core.control_step`, looped over the N plants inside :func:`batch_control_step`.

:class:`BatchCore` holds the N plants' state and generators; it is shared with the Stable-Baselines3
``VecEnv`` of :mod:`agents.sb3_vec_env`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from hydro_env.constraint import bound_margin
from hydro_env.core import (
    O_ERROR,
    O_MARGIN,
    O_REWARD,
    STATUS_OK,
    TERMINATION,
    CoreArrays,
    control_step,
    new_work,
    observe,
)
from hydro_env.env import validate_action
from hydro_env.jit import njit
from hydro_env.measurement import M_F1, M_F2, M_YD, N_MEAS
from hydro_env.observation import N_OBS, OBS_LIMIT, learner_observation
from hydro_env.scenario import Scenario
from hydro_env.scenarios import make_scenario

MODE_SKIP, MODE_STEP, MODE_RESET = 0, 1, 2
# columns of BatchCore.out
B_ERROR, B_MARGIN, B_REWARD, B_U, B_UREQ = range(5)
N_BOUT = 5


@njit
def batch_control_step(mode, actions, x0, x, k, prev_action, work, normals, meas, out, obs, status,
                       terminated, truncated, saturated, n_sub, h, dt, n_steps, u_max, penalty,
                       plant, dist, noise, ref, bnd, error_scale, scales):
    """One control period (mode MODE_STEP) or a reset (MODE_RESET) of each env i; MODE_SKIP: untouched.

    The same arithmetic as ``HydroServoEnv.step`` / ``reset``: actions[i, 0] in [-1, 1] (saturated
    here), normals[i] drawn by the caller. out[i] = [true error, margin, reward (with the
    termination penalty), applied voltage, requested voltage]; for a reset [error, margin, 0, 0, 0].
    """
    cout = np.zeros(3)
    for i in range(mode.shape[0]):
        m = mode[i]
        if m == MODE_STEP:
            a = actions[i, 0]
            a_sat = min(max(a, -1.0), 1.0)
            u = a_sat * u_max
            t = k[i] * dt
            st = control_step(t, x[i], u, n_sub, h, plant, dist, work[i], normals[i], noise, ref,
                              bnd, meas[i], error_scale, cout)
            k[i] += 1
            prev_action[i] = a_sat
            term = st != STATUS_OK
            reward = cout[O_REWARD]
            if term:
                reward -= penalty
            status[i] = st
            terminated[i] = term
            truncated[i] = (not term) and k[i] >= n_steps
            saturated[i] = u != a * u_max
            out[i, B_ERROR] = cout[O_ERROR]
            out[i, B_MARGIN] = cout[O_MARGIN]
            out[i, B_REWARD] = reward
            out[i, B_U] = u
            out[i, B_UREQ] = a * u_max
            learner_observation(meas[i], a_sat, scales, obs[i])
        elif m == MODE_RESET:
            xi = x[i]
            xi[:] = x0[i]
            k[i] = 0
            prev_action[i] = 0.0
            mi = meas[i]
            observe(0.0, xi, normals[i], noise, ref, bnd, mi)
            status[i] = STATUS_OK
            terminated[i] = False
            truncated[i] = False
            saturated[i] = False
            out[i, B_ERROR] = xi[0] - mi[M_YD]
            out[i, B_MARGIN] = bound_margin(xi[0], mi[M_F1], mi[M_F2])
            out[i, B_REWARD] = 0.0
            out[i, B_U] = 0.0
            out[i, B_UREQ] = 0.0
            learner_observation(mi, 0.0, scales, obs[i])


@njit
def all_finite(a):
    for v in a.flat:
        if not math.isfinite(v):
            return False
    return True


def _seed_list(seed: int | Sequence[int | None] | None, n: int) -> list[int | None]:
    """gymnasium's vector seeding: None -> [None]*n, int s -> [s, s+1, ...], or a list of length n."""
    if seed is None:
        return [None] * n
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
        return [int(seed) + i for i in range(n)]
    seeds = list(seed)
    if len(seeds) != n:
        raise ValueError(f"seed is a list of length {len(seeds)}; expected num_envs = {n} seeds")
    return seeds


class BatchCore:
    """N plants of one scenario: state arrays, per-env generators and the compiled batch step.

    Arrays are owned and reused; callers copy what they hand out.
    """

    def __init__(self, scenario: Scenario, num_envs: int) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        n = self.num_envs = int(num_envs)
        self.scenario = scenario
        self.core = c = CoreArrays.from_scenario(scenario)
        self.penalty = float(scenario.termination_penalty)
        self.x0_default = np.tile(c.x0, (n, 1))
        self.x0 = self.x0_default.copy()
        self.x = self.x0_default.copy()
        self.k = np.zeros(n, dtype=np.int64)
        self.prev_action = np.zeros(n)
        self.work = np.stack([new_work() for _ in range(n)])
        self.normals = np.zeros((n, 4))
        self.meas = np.zeros((n, N_MEAS))
        self.out = np.zeros((n, N_BOUT))
        self.obs = np.zeros((n, N_OBS))
        self.status = np.zeros(n, dtype=np.int64)
        self.terminated = np.zeros(n, dtype=np.bool_)
        self.truncated = np.zeros(n, dtype=np.bool_)
        self.saturated = np.zeros(n, dtype=np.bool_)
        self.mode = np.full(n, MODE_STEP, dtype=np.int64)
        self.zero_actions = np.zeros((n, 1))
        self.rngs: list[np.random.Generator | None] = [None] * n
        self.seeds: list[int | None] = [None] * n

    # ------------------------------------------------------------------ generators
    def seed(self, i: int, seed: int | None) -> None:
        """As ``gymnasium.Env.reset(seed=...)``: a new generator for a seed, else keep the current one."""
        if seed is not None or self.rngs[i] is None:
            self.rngs[i], self.seeds[i] = seeding.np_random(seed)

    def draw(self, idx: Sequence[int] | np.ndarray | None = None) -> None:
        """Draw this period's normals of envs idx (all when None), as the single env does."""
        if not self.core.noisy:
            return
        rngs, normals = self.rngs, self.normals
        for i in range(self.num_envs) if idx is None else idx:
            rngs[i].standard_normal(out=normals[i])

    def set_y0(self, i: int, y0: float | None) -> None:
        if y0 is None:
            self.x0[i] = self.x0_default[i]
        else:
            self.x0[i] = CoreArrays.from_scenario(self.scenario, y0=float(y0)).x0

    def actions(self, actions: Any) -> np.ndarray:
        """``validate_action(actions, n=num_envs)``, with a fast path for a float (N, 1) array."""
        if (type(actions) is np.ndarray and actions.shape == self.zero_actions.shape
                and actions.dtype.kind == "f"):
            acts = actions.astype(np.float64)
            if all_finite(acts):
                return acts
        return validate_action(actions, n=self.num_envs)  # converts, or raises naming the values

    # ------------------------------------------------------------------ the compiled call
    def run(self, mode: np.ndarray, actions: np.ndarray | None = None, x0: np.ndarray | None = None
            ) -> None:
        c = self.core
        batch_control_step(mode, self.zero_actions if actions is None else actions,
                           self.x0_default if x0 is None else x0, self.x, self.k, self.prev_action,
                           self.work, self.normals, self.meas, self.out, self.obs, self.status,
                           self.terminated, self.truncated, self.saturated, c.n_sub, c.h, c.dt,
                           c.n_steps, c.u_max, self.penalty, c.plant, c.dist, c.noise, c.ref,
                           c.bounds, c.error_scale, c.obs_scales)

    def reset_envs(self, idx: np.ndarray, seeds: Sequence[int | None], y0: Sequence[float | None]
                   ) -> None:
        """Reset envs idx with their seeds and initial positions (None: the scenario's)."""
        mode = np.zeros(self.num_envs, dtype=np.int64)
        mode[idx] = MODE_RESET
        for i, s, y in zip(idx, seeds, y0, strict=True):
            self.seed(int(i), s)
            self.set_y0(int(i), y)
        self.draw(idx)
        self.run(mode, x0=self.x0)

    def reset_info_arrays(self) -> dict[str, np.ndarray]:
        """The single env's reset info {t, error, margin} of every env (valid where just reset)."""
        return {"t": self.k * self.core.dt, "error": self.out[:, B_ERROR].copy(),
                "margin": self.out[:, B_MARGIN].copy()}

    def observations(self, idx: Any = slice(None)) -> np.ndarray:
        return self.obs[idx].astype(np.float32)

    def termination_names(self, idx: np.ndarray) -> list[str]:
        """info["termination"] of ended envs idx: 'constraint', 'numerical' or 'time'."""
        return [TERMINATION[int(self.status[i])] if self.terminated[i] else "time" for i in idx]


def _parse_y0(y0: Any, n: int) -> list[float | None]:
    if y0 is None:
        return [None] * n
    if np.ndim(y0) == 0:
        return [float(y0)] * n
    vals = list(np.asarray(y0, dtype=np.float64).reshape(-1))
    if len(vals) != n:
        raise ValueError(f"options['y0'] has {len(vals)} values; expected a scalar or {n}")
    return [float(v) for v in vals]


class HydroServoVectorEnv(VectorEnv):
    """``num_envs`` HydroServo-v0 plants of one scenario, stepped in one compiled call per step.

    Equal bit for bit to ``gymnasium.vector.SyncVectorEnv`` over ``num_envs`` ``gym.make(
    "HydroServo-v0", scenario=..., **overrides)`` environments with the same ``autoreset_mode``
    (observations, rewards, terminations, truncations and infos, including the ``_key`` masks), and
    ``reset(seed=s)`` seeds env i with ``s + i`` (or ``seed=[s0, ..., sN-1]``) as SyncVectorEnv does.

    **Autoreset**: ``autoreset_mode="NextStep"`` (gymnasium's default,
    ``gymnasium.vector.AutoresetMode.NEXT_STEP``): the step after an episode ended resets that env
    instead of stepping it (its action is ignored; reward 0, terminated and truncated False, infos
    the reset's ``t``, ``error``, ``margin``). Also ``"SameStep"`` (reset in the same step;
    ``infos["final_obs"]`` and ``infos["final_info"]``) and ``"Disabled"`` (stepping an ended env
    raises; reset it with ``reset(options={"reset_mask": mask})``).

    **Spaces**: ``Box(-1, 1, (num_envs, 1), float32)`` actions and ``Box(-20, 20, (num_envs, 14),
    float32)`` observations (``single_action_space`` / ``single_observation_space`` as the single
    env's). Actions are validated like ``hydro_env.env.validate_action(action, n=num_envs)``
    (shape (N, 1) or (N,), finite; values outside [-1, 1] saturated).

    **Infos**: dict of arrays ``error``, ``u``, ``u_requested``, ``saturated``, ``t``, ``margin`` and
    ``termination`` (object array) where an episode ended, each with its ``_key`` mask.

    **Reset options**: ``y0`` (a scalar or one per env) and ``reset_mask`` (bool array of shape
    (num_envs,)), as for the single env and SyncVectorEnv. Extra: :attr:`measurement` (N, 12) and
    :attr:`true_state` (N, 5), as the single env's properties.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, scenario: str | Scenario = "example3",
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
                 render_mode: None = None, **overrides: Any) -> None:
        super().__init__()
        if render_mode is not None:
            raise ValueError(f"render_mode = {render_mode!r}: the vector env does not render; "
                             "allowed: None")
        self.autoreset_mode = (autoreset_mode if isinstance(autoreset_mode, AutoresetMode)
                               else AutoresetMode(autoreset_mode))
        self.scenario: Scenario = make_scenario(scenario, **overrides)
        self._b = BatchCore(self.scenario, num_envs)
        self.num_envs = self._b.num_envs
        self.metadata = {"render_modes": [], "autoreset_mode": self.autoreset_mode}
        self.render_mode = None
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.single_observation_space = spaces.Box(-OBS_LIMIT, OBS_LIMIT, shape=(N_OBS,),
                                                   dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._needs_reset = np.ones(self.num_envs, dtype=np.bool_)
        self._ones = np.ones(self.num_envs, dtype=np.bool_)

    # ------------------------------------------------------------------ extras
    @property
    def measurement(self) -> np.ndarray:
        """(num_envs, 12) raw noisy measurements in SI units (a copy); see MEASUREMENT_FIELDS."""
        return self._b.meas.copy()

    @property
    def true_state(self) -> np.ndarray:
        """(num_envs, 5) true plant states [y, v, P1, P2, valve command] (a copy)."""
        return self._b.x.copy()

    @property
    def np_random(self) -> tuple[np.random.Generator | None, ...]:
        """The sub-environments' generators (as SyncVectorEnv.np_random)."""
        return tuple(self._b.rngs)

    @property
    def np_random_seed(self) -> tuple[int | None, ...]:
        return tuple(self._b.seeds)

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        n = self.num_envs
        seeds = _seed_list(seed, n)
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        y0 = _parse_y0(options.pop("y0", None), n)
        if options:
            raise TypeError(f"unknown reset option(s) {sorted(options)}; accepted: ['reset_mask', 'y0']")
        if mask is None:
            mask = np.ones(n, dtype=np.bool_)
        elif not isinstance(mask, np.ndarray) or mask.shape != (n,) or mask.dtype != np.bool_:
            raise TypeError(f"options['reset_mask'] must be a bool numpy array of shape ({n},), "
                            f"got {mask!r}")
        elif not mask.any():
            raise ValueError("options['reset_mask'] must contain at least one True value")
        idx = np.flatnonzero(mask)
        self._b.reset_envs(idx, [seeds[i] for i in idx], [y0[i] for i in idx])
        self._autoreset[idx] = False
        self._needs_reset[idx] = False
        infos: dict[str, Any] = {}
        for key, val in self._b.reset_info_arrays().items():
            _put(infos, key, val, mask)
        return self._b.observations(), infos

    def step(self, actions: Any):
        b = self._b
        acts = b.actions(actions)
        if self._needs_reset.any():
            never = np.flatnonzero(self._needs_reset).tolist()
            raise RuntimeError(f"step() before reset() of env(s) {never}; call reset() first")
        mode = b.mode
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            if self._autoreset.any():
                np.copyto(mode, np.where(self._autoreset, MODE_RESET, MODE_STEP))
                stepped = ~self._autoreset
            else:
                mode[:] = MODE_STEP
                stepped = self._ones
            # an autoreset env draws its reset normals instead of a step's: every env draws once
            b.draw()
            b.run(mode, acts)
            ended = b.terminated | b.truncated
            self._autoreset = ended.copy()
            infos = self._step_infos(stepped, ~stepped)
        else:
            if self.autoreset_mode == AutoresetMode.DISABLED and self._autoreset.any():
                raise RuntimeError(f"step() on ended env(s) {np.flatnonzero(self._autoreset).tolist()} "
                                   "with autoreset disabled; reset them with options={'reset_mask': ...}")
            mode[:] = MODE_STEP
            b.draw()
            b.run(mode, acts)
            ended = b.terminated | b.truncated
            stepped = self._ones
            if self.autoreset_mode == AutoresetMode.DISABLED or not ended.any():
                self._autoreset = ended.copy()
                infos = self._step_infos(stepped, None)
            else:
                final_obs = np.full(self.num_envs, None, dtype=object)
                for i in np.flatnonzero(ended):
                    final_obs[i] = b.obs[i].astype(np.float32)
                final_info = self._step_infos(ended, None)
                rewards, terms, truncs = b.out[:, B_REWARD].copy(), ended & b.terminated, ended & b.truncated
                idx = np.flatnonzero(ended)
                b.reset_envs(idx, [None] * idx.size, [None] * idx.size)
                infos = self._step_infos(~ended, ended)
                infos["final_obs"], infos["_final_obs"] = final_obs, ended.copy()
                infos["final_info"], infos["_final_info"] = final_info, ended.copy()
                return b.observations(), rewards, terms, truncs, infos
        return (b.observations(), b.out[:, B_REWARD].copy(), b.terminated.copy(), b.truncated.copy(),
                infos)

    def _step_infos(self, stepped: np.ndarray, reset: np.ndarray | None) -> dict[str, Any]:
        """SyncVectorEnv's dict of infos: step infos where ``stepped``, reset infos where ``reset``."""
        b = self._b
        t = b.k * b.core.dt
        if stepped.all():  # the common case: no masking needed
            cols = b.out.T.copy()
            ones = self._ones
            infos = {"error": cols[B_ERROR], "_error": ones.copy(), "u": cols[B_U], "_u": ones.copy(),
                     "u_requested": cols[B_UREQ], "_u_requested": ones.copy(),
                     "saturated": b.saturated.copy(), "_saturated": ones.copy(), "t": t,
                     "_t": ones.copy(), "margin": cols[B_MARGIN], "_margin": ones.copy()}
            ended = b.terminated | b.truncated
            if ended.any():
                names = np.full(self.num_envs, None, dtype=object)
                idx = np.flatnonzero(ended)
                names[idx] = b.termination_names(idx)
                _put(infos, "termination", names, ended)
            return infos
        out = b.out
        infos = {}
        have = stepped if reset is None else stepped | reset
        if stepped.any():
            _put(infos, "error", out[:, B_ERROR], have)
            _put(infos, "u", out[:, B_U], stepped)
            _put(infos, "u_requested", out[:, B_UREQ], stepped)
            _put(infos, "saturated", b.saturated, stepped)
            _put(infos, "t", t, have)
            _put(infos, "margin", out[:, B_MARGIN], have)
            ended = stepped & (b.terminated | b.truncated)
            if ended.any():
                names = np.full(self.num_envs, None, dtype=object)
                idx = np.flatnonzero(ended)
                names[idx] = b.termination_names(idx)
                _put(infos, "termination", names, ended)
        elif reset is not None and reset.any():
            _put(infos, "t", t, reset)
            _put(infos, "error", out[:, B_ERROR], reset)
            _put(infos, "margin", out[:, B_MARGIN], reset)
        return infos

    def render(self) -> None:
        return None

    def close_extras(self, **kwargs: Any) -> None:
        pass

    def __repr__(self) -> str:
        return f"HydroServoVectorEnv({self.scenario.name}, num_envs={self.num_envs})"


def _put(infos: dict[str, Any], key: str, values: np.ndarray, mask: np.ndarray) -> None:
    """Set infos[key] (a new array) and its ``_key`` mask, zero (None for objects) where the mask is
    False, as SyncVectorEnv fills them."""
    if values.dtype != object:
        values = np.where(mask, values, values.dtype.type(0))
    infos[key] = values
    infos[f"_{key}"] = mask.copy()


__all__ = ["BatchCore", "HydroServoVectorEnv", "batch_control_step"]
