"""Rows over real gymnasium environments: the row interface of :class:`~evorl_deap.envs.RowPhysics`
for any env id, one env instance per random stream.

The lockstep loops of the evaluation drive an env as a batch of rows: reset rows from their
own generators, step all rows under one action each. :class:`GymRows` gives that interface
over :func:`~evorl_deap.envs.make_env` instances, so an env without numpy row physics
(FrozenLake, LunarLander, a ``module:Id`` env, any ``gym.make`` keyword) runs through the same
loops. A row's "state columns" are one integer column: the handle of its env instance.

The one idea: a row's random stream *is* its env's ``np_random``. The first time a generator
resets a row, a new instance is made and given that generator; later resets with the same
generator reuse the instance, so its stream continues from episode to episode exactly as one
env seeded once by ``reset(seed=s)`` continues (gymnasium's ``reset(seed=s)`` makes a
generator equal to ``np.random.default_rng(s)``; resets and stochastic steps both draw from
it). :meth:`GymRows.vector_reset` gives row ``j`` the generator ``default_rng(seed + j)``, as
``make_vec_env(env_id, n).reset(seed=seed)`` seeds its sub-envs.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from evorl_deap.envs.factory import BATCHED_ENV_IDS, env_spec, make_env, row_physics

__all__ = ["GymRows", "gym_rows"]


class GymRows:
    """Rows of one env id, each row a live gymnasium env instance (see the module docstring).

    ``reset``, ``vector_reset`` and ``step`` have the signatures of
    :class:`~evorl_deap.envs.RowPhysics`'s; ``step`` returns the *true* reward
    (``info["true_reward"]``). A row whose episode ended is not stepped again until it is
    reset: it keeps its last observation, earns 0 and stays terminated.
    Observations are ``(n, *shape)`` arrays for a ``Box`` space and ``(n, 1)`` int64 for a
    ``Discrete`` one.

    :param make: makes one env instance (a :class:`~evorl_deap.envs.RewardlessStates`).
    """

    def __init__(self, make) -> None:
        self._make = make
        probe = make()
        try:
            self.observation_space = probe.observation_space
            self.action_space = probe.action_space
            self.binning = probe.binning
            self.mask = probe.mask
            spec = probe.spec
            #: Episodes are truncated after this many steps (the instance's time limit).
            self.max_steps = int(spec.max_episode_steps)
        finally:
            probe.close()
        self.discrete = isinstance(self.observation_space, spaces.Discrete)
        self._envs: list[gym.Env] = []
        self._ended: list[bool] = []
        self._last: list[Any] = []
        self._handle: dict[int, int] = {}
        self._streams: list[np.random.Generator] = []

    def _instance(self, rng: np.random.Generator) -> int:
        handle = self._handle.get(id(rng))
        if handle is None:
            env = self._make()
            env.unwrapped.np_random = rng
            handle = len(self._envs)
            self._envs.append(env)
            self._ended.append(False)
            self._last.append(None)
            self._handle[id(rng)] = handle
            self._streams.append(rng)  # keeps id(rng) unique while the instance lives
        return handle

    def _obs_batch(self, obs: Sequence[Any]) -> np.ndarray:
        if self.discrete:
            return np.array([int(o) for o in obs], dtype=np.int64).reshape(-1, 1)
        return np.stack([np.asarray(o) for o in obs])

    def reset(self, rngs: Sequence[np.random.Generator]) -> tuple[np.ndarray, np.ndarray]:
        """``(cols, obs)`` of fresh rows, one per generator (the generator's own instance)."""
        handles = [self._instance(rng) for rng in rngs]
        obs = []
        for h in handles:
            o, _ = self._envs[h].reset()
            self._ended[h] = False
            self._last[h] = o
            obs.append(o)
        return np.array([handles], dtype=np.int64), self._obs_batch(obs)

    def vector_reset(self, seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``(cols, obs)`` of the ``n`` rows that ``make_vec_env(env_id, n).reset(seed=seed)``
        draws: row ``j`` from ``default_rng(seed + j)``."""
        return self.reset([np.random.default_rng(seed + j) for j in range(n)])

    def step(self, cols: np.ndarray,
             actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(cols, terminated, obs, true_reward)`` of one step of every row."""
        handles = cols[0].tolist()
        n = len(handles)
        terminated = np.zeros(n, dtype=bool)
        reward = np.zeros(n, dtype=np.float64)
        obs = []
        for r, (h, a) in enumerate(zip(handles, np.asarray(actions).tolist())):
            if self._ended[h]:
                terminated[r] = True
                obs.append(self._last[h])
                continue
            o, rew, term, trunc, info = self._envs[h].step(int(a))
            reward[r] = float(info.get("true_reward", rew))
            terminated[r] = bool(term)
            self._ended[h] = bool(term or trunc)
            self._last[h] = o
            obs.append(o)
        return cols, terminated, self._obs_batch(obs), reward

    def check(self, obs: np.ndarray, where: str) -> None:
        """Refuse NaN and infinite observations (a batch, ``(n, *shape)``) of a ``Box``
        space: ValueError naming ``where``, the first bad observation and the space.

        Observations outside a finite space's bounds are allowed (LunarLander leaves them
        legitimately): the rewardless wrapper warns once and clips them for binning only.
        """
        if self.discrete:
            return
        arr = np.asarray(obs)
        finite = np.isfinite(arr.reshape(len(arr), -1)).all(axis=1)
        if not finite.all():
            bad = arr[~finite][0]
            kind = "a NaN" if np.isnan(bad).any() else "an infinite"
            raise ValueError(
                f"the environment returned {kind} observation during {where}: {bad.tolist()} "
                f"(observation space {self.observation_space})"
            )

    def close(self) -> None:
        """Close every instance."""
        for env in self._envs:
            env.close()
        self._envs.clear()
        self._handle.clear()
        self._streams.clear()


def gym_rows(env_id: str, rewardless: float = 0.0, *, mask_seed: Any = 0, bins=None,
             ranges=None, **gym_kwargs: Any) -> GymRows:
    """:class:`GymRows` of ``make_env(env_id, rewardless, mask_seed=mask_seed, bins=bins,
    ranges=ranges, **gym_kwargs)`` instances (one rewardless mask for every row).

    :param env_id: a gymnasium id with a ``Discrete`` action space.
    :param rewardless: share of rewardless bins (the rows' ``mask``), in [0, 1].
    :param mask_seed: chooses the rewardless bins.
    :param bins: bins per dimension (default by id).
    :param ranges: clipping ranges per dimension (default by id).
    :param gym_kwargs: passed to ``gym.make`` (e.g. ``is_slippery=False``).
    """
    def make():
        return make_env(env_id, rewardless, mask_seed=mask_seed, bins=bins, ranges=ranges,
                        **gym_kwargs)

    return GymRows(make)


def env_rows(env_id: str, env_kwargs: dict | None = None, **rows_kwargs: Any):
    """``(rows, max_steps, check)``: what the evaluation's loops step for ``env_id``. Its
    :class:`~evorl_deap.envs.RowPhysics` where it has them and no ``gym.make`` keyword is given
    (no observation check needed), else ``gym_rows(env_id, **rows_kwargs, **env_kwargs)`` with
    its episode limit and, for a ``Box`` observation space, its :meth:`GymRows.check`.
    """
    if env_id in BATCHED_ENV_IDS and not env_kwargs:
        return row_physics(env_id), int(env_spec(env_id).max_episode_steps), None
    rows = gym_rows(env_id, **rows_kwargs, **(env_kwargs or {}))
    return rows, rows.max_steps, None if rows.discrete else rows.check
