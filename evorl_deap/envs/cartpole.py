"""CartPole dynamics over a batch of states, step for step equal to gymnasium's ``CartPoleEnv``.

gymnasium ships a numpy ``CartPoleVectorEnv``, but it draws every row's resets from one shared
generator, so a row's trajectory depends on how many rows there are and when the others end.
A population-batched evaluator needs each row to follow its own seed, so this module gives the
same physics as pure functions over arrays (:func:`step_batch`, :func:`reset_batch`,
:func:`obs_batch`) and :class:`CartPoleVectorEnv`, a ``VectorEnv`` whose rows each own a
generator (see :class:`~evorl_deap.envs.vector.BatchedVectorEnv`).

The arithmetic is the reference's, operation for operation (Euler integration, the default),
so states agree bit for bit with ``gym.make("CartPole-v1").unwrapped`` stepped on the same
actions. A state row is ``(x, x_dot, theta, theta_dot)`` in float64.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from gymnasium import spaces

from evorl_deap.envs.vector import BatchedVectorEnv

__all__ = [
    "CartPoleVectorEnv",
    "FORCE_MAG",
    "THETA_THRESHOLD",
    "X_THRESHOLD",
    "obs_batch",
    "reset_batch",
    "step_batch",
]

GRAVITY = 9.8
MASSCART = 1.0
MASSPOLE = 0.1
TOTAL_MASS = MASSPOLE + MASSCART
LENGTH = 0.5
POLEMASS_LENGTH = MASSPOLE * LENGTH
FORCE_MAG = 10.0
TAU = 0.02
#: Termination bounds: 12 degrees of pole angle, 2.4 m of cart position.
THETA_THRESHOLD = 12 * 2 * math.pi / 360
X_THRESHOLD = 2.4

_DEFAULT_LOW, _DEFAULT_HIGH = -0.05, 0.05


_FORCE = np.array([-FORCE_MAG, FORCE_MAG])
_BOUNDS = np.array([[X_THRESHOLD], [THETA_THRESHOLD]])


def _step_cols(cols: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The reference's Euler step on states stored as columns, shape ``(4, n)``."""
    x_dot, theta, theta_dot = cols[1], cols[2], cols[3]
    force = _FORCE[action]
    costheta = np.cos(theta)
    sintheta = np.sin(theta)
    temp = (force + POLEMASS_LENGTH * np.square(theta_dot) * sintheta) / TOTAL_MASS
    thetaacc = (GRAVITY * sintheta - costheta * temp) / (
        LENGTH * (4.0 / 3.0 - MASSPOLE * np.square(costheta) / TOTAL_MASS)
    )
    xacc = temp - POLEMASS_LENGTH * thetaacc * costheta / TOTAL_MASS
    # x + tau * x_dot, ... for the four variables at once (elementwise the same operations).
    rates = np.stack((x_dot, xacc, theta_dot, thetaacc))
    rates *= TAU
    rates += cols
    # |v| > bound is (v < -bound) | (v > bound), NaN included (both False).
    terminated = (np.abs(rates[0::2]) > _BOUNDS).any(axis=0)
    return rates, terminated


def _cols(state: np.ndarray) -> np.ndarray:
    state = np.asarray(state, dtype=np.float64)
    if state.ndim != 2 or state.shape[1] != 4:
        raise ValueError(f"state must have shape (n, 4); got {state.shape}")
    return np.array(state.T, order="C")


def step_batch(state: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One CartPole step for every row.

    :param state: states, shape ``(n, 4)``, float64.
    :param action: actions in ``{0, 1}`` (push left, push right), shape ``(n,)``.
    :returns: ``(new_state, terminated)``, shapes ``(n, 4)`` and ``(n,)``.
    """
    cols, terminated = _step_cols(_cols(state), np.asarray(action))
    return cols.T.copy(), terminated


def obs_batch(state: np.ndarray) -> np.ndarray:
    """Observations (the state as float32), shape ``(n, 4)``.

    :param state: states, shape ``(n, 4)``.
    """
    return np.asarray(state).astype(np.float32)


def reset_batch(
    rng: np.random.Generator | Sequence[np.random.Generator],
    n: int | None = None,
    low: float = _DEFAULT_LOW,
    high: float = _DEFAULT_HIGH,
) -> np.ndarray:
    """Initial states drawn as the reference draws them (uniform in ``[low, high)``, float64).

    :param rng: one generator for all ``n`` rows, drawn as gymnasium's ``CartPoleVectorEnv``
        draws them (one ``(4, n)`` block), or one generator per row (row ``i`` then equals a
        ``CartPoleEnv`` whose ``np_random`` is ``rng[i]``).
    :param n: number of rows; required with a single generator.
    :param low: lower bound of every state variable.
    :param high: upper bound of every state variable.
    :returns: states, shape ``(n, 4)``.
    """
    if isinstance(rng, np.random.Generator):
        if n is None:
            raise ValueError("n is required when rng is a single Generator")
        return rng.uniform(low=low, high=high, size=(4, n)).T.copy()
    rows = [g.uniform(low=low, high=high, size=(4,)) for g in rng]
    return np.array(rows, dtype=np.float64).reshape(len(rows), 4)


class CartPoleVectorEnv(BatchedVectorEnv):
    """``num_envs`` CartPole environments stepped as one numpy batch, one generator per row.

    Same spaces, rewards, terminations and truncation (at ``max_episode_steps``: 200 for
    CartPole-v0, 500 for v1) as ``gym.make``. Autoreset follows gymnasium's ``NEXT_STEP``
    mode: see :class:`~evorl_deap.envs.vector.BatchedVectorEnv`.

    :param num_envs: number of rows (>= 1).
    :param max_episode_steps: truncation limit.
    :param sutton_barto_reward: the reference's alternative reward (0 per step, -1 on
        termination) instead of 1 per step.
    """

    def __init__(
        self, num_envs: int = 1, max_episode_steps: int = 500, sutton_barto_reward: bool = False
    ) -> None:
        if not isinstance(sutton_barto_reward, bool):
            raise TypeError(f"sutton_barto_reward must be a bool; got {sutton_barto_reward!r}")
        self.sutton_barto_reward = sutton_barto_reward
        high = np.array(
            [X_THRESHOLD * 2, np.inf, THETA_THRESHOLD * 2, np.inf], dtype=np.float32
        )
        super().__init__(
            num_envs,
            max_episode_steps,
            spaces.Box(-high, high, dtype=np.float32),
            n_actions=2,
            default_bounds=(_DEFAULT_LOW, _DEFAULT_HIGH),
        )

    def _reset_rows(self, rngs, low, high):
        return reset_batch(rngs, low=low, high=high)

    def _step_cols(self, cols, actions):
        cols, terminated = _step_cols(cols, actions)
        return cols, terminated, cols.T.astype(np.float32)

    def _observe_rows(self, rows):
        return obs_batch(rows)

    def _reward(self, terminated):
        if self.sutton_barto_reward:
            return np.where(terminated, -1.0, 0.0)
        return np.ones(terminated.shape)
