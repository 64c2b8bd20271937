"""MountainCar-v0 dynamics over a batch of states, step for step equal to gymnasium's env.

Pure module-level functions over arrays (:func:`step_batch`, :func:`reset_batch`,
:func:`obs_batch`) for population-batched evaluators, :class:`MountainCarPhysics` (them as a
:class:`~evorl_deap.envs.rows.RowPhysics`) and :class:`MountainCarVectorEnv`, a gymnasium
``VectorEnv`` over that. The update, the clipping of speed and position, the
inelastic left wall and the goal test are the reference's, in the reference's order, written
once as a numba kernel that steps each row and writes its observation in the same pass (a
numpy version pays a dozen array calls per step, which dominates at the few dozen rows a
population's last episodes leave).

A state row is ``(position, velocity)`` in float64, as in ``MountainCarEnv.state``.
"""

from __future__ import annotations

from collections.abc import Sequence
from math import cos

import numpy as np
from gymnasium import spaces
from numba import njit

from evorl_deap.envs.rows import RowPhysics
from evorl_deap.envs.vector import BatchedVectorEnv
from evorl_deap.kernels import interruptible

__all__ = [
    "MountainCarPhysics",
    "FORCE",
    "GOAL_POSITION",
    "GRAVITY",
    "MAX_POSITION",
    "MAX_SPEED",
    "MIN_POSITION",
    "MountainCarVectorEnv",
    "obs_batch",
    "reset_batch",
    "step_batch",
]

MIN_POSITION = -1.2
MAX_POSITION = 0.6
MAX_SPEED = 0.07
GOAL_POSITION = 0.5
FORCE = 0.001
GRAVITY = 0.0025

_DEFAULT_LOW, _DEFAULT_HIGH = -0.6, -0.4


@interruptible
@njit(cache=True)
def _step_kernel(cols, actions, goal_velocity):
    # MountainCarEnv.step per row, statement for statement.
    n = cols.shape[1]
    out = np.empty((2, n))
    terminated = np.empty(n, dtype=np.bool_)
    obs = np.empty((n, 2), dtype=np.float32)
    for i in range(n):
        position = cols[0, i]
        velocity = cols[1, i]
        velocity += (actions[i] - 1) * FORCE + cos(3 * position) * (-GRAVITY)
        velocity = min(max(velocity, -MAX_SPEED), MAX_SPEED)
        position += velocity
        position = min(max(position, MIN_POSITION), MAX_POSITION)
        if position == MIN_POSITION and velocity < 0:
            velocity = 0.0
        terminated[i] = position >= GOAL_POSITION and velocity >= goal_velocity
        out[0, i] = position
        out[1, i] = velocity
        obs[i, 0] = position
        obs[i, 1] = velocity
    return out, terminated, obs


def _step_cols(cols: np.ndarray, actions: np.ndarray, goal_velocity: float):
    # One array layout and dtype per argument, so the kernel is compiled (and cached) once.
    return _step_kernel(np.ascontiguousarray(cols, dtype=np.float64),
                        np.ascontiguousarray(actions, dtype=np.int64), float(goal_velocity))


def _cols(state: np.ndarray) -> np.ndarray:
    state = np.asarray(state, dtype=np.float64)
    if state.ndim != 2 or state.shape[1] != 2:
        raise ValueError(f"state must have shape (n, 2); got {state.shape}")
    return np.array(state.T, order="C")


def step_batch(
    state: np.ndarray, action: np.ndarray, goal_velocity: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """One MountainCar step for every row.

    :param state: states, shape ``(n, 2)``, float64.
    :param action: actions in ``{0, 1, 2}`` (push left, none, right), shape ``(n,)``.
    :param goal_velocity: the reference's ``goal_velocity`` (0 for MountainCar-v0).
    :returns: ``(new_state, terminated)``, shapes ``(n, 2)`` and ``(n,)``.
    """
    cols, terminated, _ = _step_cols(_cols(state), action, goal_velocity)
    return cols.T.copy(), terminated


def obs_batch(state: np.ndarray) -> np.ndarray:
    """Observations ``(position, velocity)`` as float32, shape ``(n, 2)``.

    :param state: states, shape ``(n, 2)``.
    """
    return np.asarray(state).astype(np.float32)


def reset_batch(
    rng: np.random.Generator | Sequence[np.random.Generator],
    n: int | None = None,
    low: float = _DEFAULT_LOW,
    high: float = _DEFAULT_HIGH,
) -> np.ndarray:
    """Initial states as ``MountainCarEnv.reset`` draws them: position uniform, velocity 0.

    :param rng: one generator for all ``n`` rows, or one generator per row (row ``i`` then
        equals a reference env whose ``np_random`` is ``rng[i]``).
    :param n: number of rows; required with a single generator.
    :param low: lower bound of the initial position.
    :param high: upper bound of the initial position.
    :returns: states, shape ``(n, 2)``, float64.
    """
    if isinstance(rng, np.random.Generator):
        if n is None:
            raise ValueError("n is required when rng is a single Generator")
        position = rng.uniform(low=low, high=high, size=n)
    else:
        position = np.array([g.uniform(low=low, high=high) for g in rng], dtype=np.float64)
    state = np.zeros((position.shape[0], 2))
    state[:, 0] = position
    return state


class MountainCarPhysics(RowPhysics):
    """MountainCar-v0's :class:`~evorl_deap.envs.rows.RowPhysics`.

    :param goal_velocity: minimum velocity at the goal (the reference's ``goal_velocity``).
    """

    n_actions = 3
    default_bounds = (_DEFAULT_LOW, _DEFAULT_HIGH)

    def __init__(self, goal_velocity: float = 0.0) -> None:
        self.goal_velocity = float(goal_velocity)
        low = np.array([MIN_POSITION, -MAX_SPEED], dtype=np.float32)
        high = np.array([MAX_POSITION, MAX_SPEED], dtype=np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)

    def reset_rows(self, rngs, low=None, high=None):
        return reset_batch(rngs, None, *self.bounds(low, high))

    def step_cols(self, cols, actions):
        return _step_cols(cols, actions, self.goal_velocity)

    def observe_rows(self, rows):
        return obs_batch(rows)

    def reward(self, terminated):
        return np.full(terminated.shape, -1.0)


class MountainCarVectorEnv(BatchedVectorEnv):
    """``num_envs`` MountainCar-v0 environments stepped as one numpy batch.

    Same spaces, rewards (-1 per step), terminations and truncation (at
    ``max_episode_steps``) as ``gym.make("MountainCar-v0")``. Autoreset follows gymnasium's
    ``NEXT_STEP`` mode: see :class:`~evorl_deap.envs.vector.BatchedVectorEnv`.

    :param num_envs: number of rows (>= 1).
    :param max_episode_steps: truncation limit (MountainCar-v0 registers 200).
    :param goal_velocity: minimum velocity at the goal (the reference's ``goal_velocity``).
    """

    def __init__(
        self, num_envs: int = 1, max_episode_steps: int = 200, goal_velocity: float = 0.0
    ) -> None:
        super().__init__(num_envs, max_episode_steps, MountainCarPhysics(goal_velocity))

    @property
    def goal_velocity(self) -> float:
        """Minimum velocity at the goal."""
        return self.physics.goal_velocity
