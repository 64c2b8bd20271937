"""A tiny custom environment registered by module path, as a user's own package would be.

Importing this module registers ``GridWorld-v0`` (no time limit: the library's default episode
cap applies), so ``gym.make("tests.envs_beyond.gridworld:GridWorld-v0")`` and ``evorl-deap run
--env tests.envs_beyond.gridworld:GridWorld-v0`` work in any process.

The agent walks on a ``size`` x ``size`` grid from the top-left corner to the bottom-right one;
every step costs 1 and reaching the goal ends the episode with +10. The observation is the
position scaled to [0, 1] per axis, a ``Box`` of shape (2,); with ``one_dim=True`` it is the
row-major cell number scaled to [0, 1], a ``Box`` of shape (1,).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

ENV_ID = "GridWorld-v0"
MODULE_ID = f"{__name__}:{ENV_ID}"

_MOVES = ((0, 1), (1, 0), (0, -1), (-1, 0))  # right, down, left, up


class GridWorld(gym.Env):
    """Walk from (0, 0) to (size - 1, size - 1); actions right, down, left, up."""

    metadata = {"render_modes": []}

    def __init__(self, size: int = 4, one_dim: bool = False):
        if isinstance(size, bool) or not isinstance(size, int) or size < 2:
            raise ValueError(f"size must be an integer >= 2; got {size!r}")
        self.size = size
        self.one_dim = bool(one_dim)
        self.observation_space = spaces.Box(0.0, 1.0, shape=(1 if one_dim else 2,),
                                            dtype=np.float32)
        self.action_space = spaces.Discrete(4)
        self._pos = (0, 0)

    def _obs(self) -> np.ndarray:
        if self.one_dim:
            cell = self._pos[0] * self.size + self._pos[1]
            return np.asarray([cell / (self.size * self.size - 1)], dtype=np.float32)
        return np.asarray(self._pos, dtype=np.float32) / (self.size - 1)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._pos = (0, 0)
        return self._obs(), {}

    def step(self, action):
        dr, dc = _MOVES[int(action)]
        row = min(max(self._pos[0] + dr, 0), self.size - 1)
        col = min(max(self._pos[1] + dc, 0), self.size - 1)
        self._pos = (row, col)
        done = self._pos == (self.size - 1, self.size - 1)
        return self._obs(), (10.0 if done else -1.0), done, False, {}


if ENV_ID not in gym.registry:
    gym.register(ENV_ID, entry_point=GridWorld)
