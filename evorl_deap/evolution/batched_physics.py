"""The batched physics of the population-batched evaluation, and its observation keys.

:class:`Physics` drives the numpy dynamics of one env id (CartPole-v0/v1, Acrobot-v1,
MountainCar-v0; :data:`BATCHED_ENV_IDS`) row by row, each row reset when it chooses and from
its own generator. The one idea: those physics equal gymnasium's bit for bit and draw the
initial states the reference envs draw from the same seeds, so a batched row replays the
per-individual env exactly. :class:`CellIndex` and :class:`Cells` turn observations into
``Binning`` cells with the same arithmetic; :func:`scalar_cells` and :data:`F32` give the
plain-float CartPole loop the same constants and rounding.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import gymnasium as gym
import numpy as np

from evorl_deap.envs.acrobot import AcrobotVectorEnv
from evorl_deap.envs.cartpole import CartPoleVectorEnv
from evorl_deap.envs.cartpole import reset_batch as cartpole_reset
from evorl_deap.envs.mountaincar import MountainCarVectorEnv

__all__ = ["BATCHED_ENV_IDS", "PHYSICS", "F32", "CellIndex", "Cells", "Physics", "observation",
           "scalar_cells"]

PHYSICS = {
    "CartPole-v0": CartPoleVectorEnv,
    "CartPole-v1": CartPoleVectorEnv,
    "Acrobot-v1": AcrobotVectorEnv,
    "MountainCar-v0": MountainCarVectorEnv,
}
#: Environment ids with batched physics; others are evaluated one individual at a time.
BATCHED_ENV_IDS: tuple[str, ...] = tuple(PHYSICS)


class Physics:
    """The batched dynamics of one env id, driven row by row (rows reset when they choose)."""

    def __init__(self, env_id: str) -> None:
        spec = gym.spec(env_id)
        self.env_id = env_id
        self.max_steps = int(spec.max_episode_steps)
        self._env = PHYSICS[env_id](1, max_episode_steps=self.max_steps, **spec.kwargs)
        self.low, self.high = self._env._default_bounds
        #: CartPole with its default reward: tabular infancies run as scalar loops.
        self.scalar_cartpole = (isinstance(self._env, CartPoleVectorEnv)
                                and not self._env.sutton_barto_reward)

    def reset(self, rngs: Sequence[np.random.Generator]) -> tuple[np.ndarray, np.ndarray]:
        """``(cols, obs)`` of fresh rows, one per generator, each drawn as the reference env."""
        rows = self._env._reset_rows(list(rngs), self.low, self.high)
        return np.array(rows.T, dtype=np.float64, order="C"), self._env._observe_rows(rows)

    def maturity_reset(self, seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The ``n`` initial rows that ``make_vec_env(env_id, n).reset(seed=seed)`` draws."""
        if isinstance(self._env, CartPoleVectorEnv):
            # gymnasium's CartPoleVectorEnv: one generator, one (4, n) block.
            rows = cartpole_reset(np.random.default_rng(seed), n, self.low, self.high)
        else:
            rows = self._env._reset_rows(
                [np.random.default_rng(seed + j) for j in range(n)], self.low, self.high
            )
        return np.array(rows.T, dtype=np.float64, order="C"), self._env._observe_rows(rows)

    def step(self, cols: np.ndarray, actions: np.ndarray):
        """``(cols, terminated, obs, reward)`` of one step of every row."""
        cols, terminated, obs = self._env._step_cols(cols, actions)
        return cols, terminated, obs, self._env._reward(terminated)


class CellIndex:
    """``binning.index_batch`` for the batches of one run, with the constants prepared once.

    The same float64 arithmetic per element (shift, scale, floor, clip, dot with the
    strides), so the cells are identical.
    """

    def __init__(self, binning) -> None:
        self.binning = binning
        self._fast = not binning.discrete and binning.n_bins < 2**53
        self._low = np.asarray(binning.low, dtype=np.float64)
        counts = np.asarray(binning.counts, dtype=np.float64)
        self._scale = counts / (np.asarray(binning.high, dtype=np.float64) - self._low)
        self._top = counts - 1.0
        strides = np.ones(len(counts))
        for d in range(len(counts) - 2, -1, -1):
            strides[d] = strides[d + 1] * counts[d + 1]
        self._strides = strides

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if not self._fast:
            return self.binning.index_batch(obs)
        cells = obs.astype(np.float64)
        cells -= self._low
        cells *= self._scale
        np.floor(cells, out=cells)
        np.fmax(cells, 0.0, out=cells)  # NaN -> cell 0, as Binning
        np.minimum(cells, self._top, out=cells)
        return (cells @ self._strides).astype(np.int64)


class Cells:
    """A tabular learner's state key: its table cell (the env's cells when they are its own)."""

    def __init__(self, binning, env_binning) -> None:
        self.index = None if binning == env_binning else CellIndex(binning)

    def __call__(self, obs: np.ndarray, env_cells: np.ndarray) -> np.ndarray:
        return env_cells if self.index is None else self.index(obs)


def observation(obs: np.ndarray, env_cells: np.ndarray) -> np.ndarray:
    """A network learner's state key: the observation itself."""
    return obs


#: Four float32s: how the plain-float loop rounds an observation as the env returns it.
F32 = struct.Struct("4f")


def scalar_cells(binning) -> tuple[tuple[float, float, int, int], ...]:
    """``(low, scale, top, stride)`` per dimension: ``Binning.index``'s constants, as floats."""
    low = np.asarray(binning.low, dtype=np.float64)
    counts = np.asarray(binning.counts, dtype=np.int64)
    scale = counts.astype(np.float64) / (np.asarray(binning.high, dtype=np.float64) - low)
    strides = [1] * len(counts)
    for d in range(len(counts) - 2, -1, -1):
        strides[d] = strides[d + 1] * int(counts[d + 1])
    return tuple(zip(low.tolist(), scale.tolist(), (counts - 1).tolist(), strides))
