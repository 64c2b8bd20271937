"""The row-physics interface: one env's dynamics as pure functions over a batch of rows.

A :class:`RowPhysics` knows nothing of episodes, step counters or truncation; it resets rows
from per-row random streams, steps states (stored as columns, shape ``(state_dim, n)``, so
that every numpy call runs over ``n`` contiguous values) under one action per row, and says
what each row observes, earns and whether it terminated. The one idea: its arithmetic is the
reference env's, operation for operation, and a row's reset draws exactly what the reference
env draws from the same generator, so a row replays a seeded gymnasium env bit for bit.

Two things compose it: :class:`~evorl_deap.envs.vector.BatchedVectorEnv` adds step counters,
truncation and autoreset around it (a gymnasium ``VectorEnv``), and the population-batched
evaluation drives it row by row, each row reset when its own episode ends.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from gymnasium import spaces

__all__ = ["RowPhysics"]


class RowPhysics:
    """The batched dynamics of one environment (subclassed per env; stateless between calls).

    Subclasses set :attr:`observation_space`, :attr:`n_actions` and :attr:`default_bounds`
    and implement :meth:`reset_rows`, :meth:`step_cols`, :meth:`observe_rows` and
    :meth:`reward`.
    """

    #: The reference env's observation space (one row).
    observation_space: spaces.Box
    #: Size of the ``Discrete`` action space.
    n_actions: int
    #: Default ``(low, high)`` of the initial-state draw, as the reference env's ``reset``.
    default_bounds: tuple[float, float]

    def reset_rows(self, rngs: Sequence[np.random.Generator], low: float | None = None,
                   high: float | None = None) -> np.ndarray:
        """Initial states of ``len(rngs)`` rows, shape ``(len(rngs), state_dim)``, row ``i``
        drawn from ``rngs[i]`` as the reference env's ``reset`` draws it.

        :param rngs: one generator per row.
        :param low: lower bound of the draw (default: :attr:`default_bounds`).
        :param high: upper bound of the draw (default: :attr:`default_bounds`).
        """
        raise NotImplementedError

    def step_cols(self, cols: np.ndarray,
                  actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One step of every row: ``(new_cols, terminated, obs)``.

        :param cols: states as columns, shape ``(state_dim, n)``, float64 (not changed).
        :param actions: one valid action per row, shape ``(n,)`` (not checked here).
        """
        raise NotImplementedError

    def observe_rows(self, rows: np.ndarray) -> np.ndarray:
        """Observations of freshly reset rows (as :meth:`reset_rows` returns them)."""
        raise NotImplementedError

    def reward(self, terminated: np.ndarray) -> np.ndarray:
        """Rewards of a step, given which rows it terminated (float64)."""
        raise NotImplementedError

    def bounds(self, low: float | None, high: float | None) -> tuple[float, float]:
        """``(low, high)`` with :attr:`default_bounds` where ``None``."""
        d_low, d_high = self.default_bounds
        return (d_low if low is None else low), (d_high if high is None else high)

    def reset(self, rngs: Sequence[np.random.Generator]) -> tuple[np.ndarray, np.ndarray]:
        """``(cols, obs)`` of fresh rows at the default bounds, one row per generator."""
        rows = self.reset_rows(rngs)
        return np.array(rows.T, dtype=np.float64, order="C"), self.observe_rows(rows)

    def vector_reset(self, seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``(cols, obs)`` of the ``n`` rows that ``make_vec_env(env_id, n).reset(seed=seed)``
        draws: row ``j`` from ``default_rng(seed + j)``, as ``SyncVectorEnv`` seeds."""
        return self.reset([np.random.default_rng(seed + j) for j in range(n)])

    def step(self, cols: np.ndarray,
             actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(new_cols, terminated, obs, reward)`` of one step of every row."""
        cols, terminated, obs = self.step_cols(cols, actions)
        return cols, terminated, obs, self.reward(terminated)
