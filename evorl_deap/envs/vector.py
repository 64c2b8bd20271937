"""The shared ``VectorEnv`` shell of our batched classic-control environments.

It composes a :class:`~evorl_deap.envs.rows.RowPhysics` (reset rows, step states, observe,
reward) and adds what gymnasium's ``CartPoleVectorEnv`` adds around its physics: step
counters, truncation at ``max_episode_steps`` and ``NEXT_STEP`` autoreset. Unlike
``CartPoleVectorEnv`` every row owns its own ``np.random.Generator`` (for its first reset and
all its autoresets), so a row's trajectory does not depend on how many rows there are, and
seeding follows ``SyncVectorEnv``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.envs.classic_control import utils
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from evorl_deap.envs.rows import RowPhysics

__all__ = ["BatchedVectorEnv"]


def _check_count(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1; got {value!r}")
    return int(value)


class BatchedVectorEnv(VectorEnv):
    """Base of :class:`~evorl_deap.envs.acrobot.AcrobotVectorEnv` and
    :class:`~evorl_deap.envs.mountaincar.MountainCarVectorEnv`.

    Autoreset (gymnasium's ``AutoresetMode.NEXT_STEP``, as in ``CartPoleVectorEnv``): the step
    that ends a row's episode returns its final observation with ``terminated`` or
    ``truncated`` set; the row's *next* step ignores its action and returns the reset
    observation with reward 0 and both flags ``False``. Code that sums returns must stop a
    row at its episode end (``alive &= ~(terminated | truncated)``).

    Seeding (as ``SyncVectorEnv``): ``reset(seed=s)`` gives row ``i`` the generator
    ``np.random.default_rng(s + i)``; ``reset(seed=[s0, s1, ...])`` gives row ``i``
    ``default_rng(s_i)``, which is exactly the generator of a reference env reset with
    ``seed=s_i``. ``reset()`` without a seed keeps the rows' generators (fresh entropy on the
    very first reset).

    ``reset(options={"low": l, "high": h})`` changes the initial-state bounds, as the
    reference envs do.

    :param num_envs: number of rows (>= 1).
    :param max_episode_steps: truncation limit (>= 1).
    :param physics: the rows' dynamics (its spaces and default bounds are the env's).
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int,
        max_episode_steps: int,
        physics: RowPhysics,
    ) -> None:
        self.num_envs = _check_count("num_envs", num_envs)
        self.max_episode_steps = _check_count("max_episode_steps", max_episode_steps)
        #: The rows' dynamics.
        self.physics = physics
        self.single_observation_space = physics.observation_space
        self.observation_space = batch_space(physics.observation_space, self.num_envs)
        self.single_action_space = spaces.Discrete(physics.n_actions)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._n_actions = physics.n_actions
        self._bounds = physics.default_bounds
        self._rngs: list[np.random.Generator] | None = None
        self._cols: np.ndarray | None = None
        self.steps = np.zeros(self.num_envs, dtype=np.int64)
        self.prev_done = np.zeros(self.num_envs, dtype=np.bool_)

    @property
    def state(self) -> np.ndarray | None:
        """The physical states, shape ``(num_envs, state_dim)`` (a copy; ``None`` before reset).

        Assigning a ``(num_envs, state_dim)`` array sets every row's state (e.g. to start from
        a reference env's state); step counters are left as they are.
        """
        return None if self._cols is None else self._cols.T.copy()

    @state.setter
    def state(self, value: np.ndarray) -> None:
        value = np.asarray(value, dtype=np.float64)
        if self._cols is not None and value.shape != self._cols.T.shape:
            raise ValueError(f"state must have shape {self._cols.T.shape}; got {value.shape}")
        self._cols = np.array(value.T, order="C")

    # -- VectorEnv -------------------------------------------------------------------------
    @property
    def row_rngs(self) -> list[np.random.Generator] | None:
        """The per-row generators (``None`` before the first reset)."""
        return self._rngs

    def _seed_rows(self, seed) -> None:
        n = self.num_envs
        if seed is None:
            if self._rngs is None:
                self._rngs = [np.random.default_rng(s) for s in np.random.SeedSequence().spawn(n)]
            return
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        elif isinstance(seed, (list, tuple, np.ndarray)):
            seeds = list(seed)
            if len(seeds) != n or not all(
                isinstance(s, (int, np.integer)) and not isinstance(s, bool) for s in seeds
            ):
                raise ValueError(
                    f"seed must be None, an int or {n} ints (one per row); got {seed!r}"
                )
        else:
            raise TypeError(f"seed must be None, an int or a list of ints; got {seed!r}")
        if any(s < 0 for s in seeds):
            raise ValueError(f"seed must be non-negative; got {seed!r}")
        self._rngs = [np.random.default_rng(int(s)) for s in seeds]

    def reset(
        self,
        *,
        seed: int | list[int] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every row; see the class docstring for ``seed`` and ``options``.

        :param seed: ``None``, an int (row ``i`` uses ``seed + i``) or one int per row.
        :param options: ``{"low": ..., "high": ...}`` initial-state bounds.
        """
        self._seed_rows(seed)
        self._bounds = utils.maybe_parse_reset_bounds(options, *self.physics.default_bounds)
        rows = self.physics.reset_rows(self._rngs, *self._bounds)
        self._cols = np.array(rows.T, dtype=np.float64, order="C")
        self.steps[:] = 0
        self.prev_done[:] = False
        return self.physics.observe_rows(rows), {}

    def _check_actions(self, actions) -> np.ndarray:
        a = np.asarray(actions)
        if a.shape != (self.num_envs,) or a.dtype.kind not in "iu":
            raise ValueError(
                f"actions must be {self.num_envs} integers in [0, {self._n_actions}); got "
                f"shape {a.shape} and dtype {a.dtype}"
            )
        if a.min() < 0 or a.max() >= self._n_actions:
            raise ValueError(
                f"actions must be integers in [0, {self._n_actions}); got {a.min()}..{a.max()}"
            )
        return a

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every row (rows whose episode ended on the previous step are reset instead).

        :param actions: one action per row, shape ``(num_envs,)``.
        :returns: ``(obs, reward, terminated, truncated, info)``; ``info`` is empty.
        """
        if self._cols is None:
            raise RuntimeError("call reset() before step()")
        a = self._check_actions(actions)
        cols, terminated, obs, reward = self.physics.step(self._cols, a)
        self.steps += 1
        truncated = self.steps >= self.max_episode_steps
        if self.prev_done.any():
            done = np.flatnonzero(self.prev_done)
            rows = self.physics.reset_rows([self._rngs[i] for i in done], *self._bounds)
            cols[:, done] = rows.T
            obs[done] = self.physics.observe_rows(rows)
            self.steps[done] = 0
            reward[done] = 0.0
            terminated[done] = False
            truncated[done] = False
        self._cols = cols
        np.logical_or(terminated, truncated, out=self.prev_done)
        return obs, reward, terminated, truncated, {}
