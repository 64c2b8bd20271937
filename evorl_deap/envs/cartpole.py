"""CartPole dynamics over a batch of states, step for step equal to gymnasium's ``CartPoleEnv``.

gymnasium ships a numpy ``CartPoleVectorEnv``, but it draws every row's resets from one shared
generator, so a row's trajectory depends on how many rows there are and when the others end.
A population-batched evaluator needs each row to follow its own seed, so this module gives the
same physics as pure functions over arrays (:func:`step_batch`, :func:`reset_batch`,
:func:`obs_batch`), as :class:`CartPolePhysics` (the :class:`~evorl_deap.envs.rows.RowPhysics`
of CartPole) and :class:`CartPoleVectorEnv`, a ``VectorEnv`` whose rows each own a generator
(see :class:`~evorl_deap.envs.vector.BatchedVectorEnv`).

The arithmetic is the reference's, operation for operation (Euler integration, the default),
so states agree bit for bit with ``gym.make("CartPole-v1").unwrapped`` stepped on the same
actions. It is written once, in :func:`step_row`, on one row's floats: a plain-float loop calls
it as Python, and the batched step is a numba kernel that compiles the same function into a
loop over rows (numba keeps its operation order and calls libm's ``cos`` / ``sin``, as
``math`` does). A state row is ``(x, x_dot, theta, theta_dot)`` in float64.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence

import numpy as np
from gymnasium import spaces
from numba import njit

from evorl_deap.envs.rows import RowPhysics
from evorl_deap.envs.vector import BatchedVectorEnv
from evorl_deap.kernels import interruptible

__all__ = [
    "CartPolePhysics",
    "CartPoleVectorEnv",
    "FORCE_MAG",
    "THETA_THRESHOLD",
    "X_THRESHOLD",
    "obs_batch",
    "observe_row",
    "reset_batch",
    "step_batch",
    "step_row",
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
_F32 = struct.Struct("4f")


def step_row(x, x_dot, theta, theta_dot, force, cos=math.cos, sin=math.sin):
    """The reference's Euler step: ``(x, x_dot, theta, theta_dot, terminated)`` after it.

    Every argument is a float (one row; ``force`` is ``+-FORCE_MAG``), or every one an array of
    the rows (pass ``np.cos`` and ``np.sin``); the operations, and so the results, are the same.
    The batched step runs this function compiled (see the module docstring).

    :param force: the pushing force, ``FORCE_MAG`` for action 1, ``-FORCE_MAG`` for action 0.
    :param cos: the cosine to use (``math.cos`` for floats, ``np.cos`` for arrays).
    :param sin: the sine to use.
    """
    costheta = cos(theta)
    sintheta = sin(theta)
    temp = (force + POLEMASS_LENGTH * (theta_dot * theta_dot) * sintheta) / TOTAL_MASS
    thetaacc = (GRAVITY * sintheta - costheta * temp) / (
        LENGTH * (4.0 / 3.0 - MASSPOLE * (costheta * costheta) / TOTAL_MASS)
    )
    xacc = temp - POLEMASS_LENGTH * thetaacc * costheta / TOTAL_MASS
    x = x + TAU * x_dot
    x_dot = x_dot + TAU * xacc
    theta = theta + TAU * theta_dot
    theta_dot = theta_dot + TAU * thetaacc
    # |v| > bound is (v < -bound) | (v > bound), NaN included (both False).
    terminated = (abs(x) > X_THRESHOLD) | (abs(theta) > THETA_THRESHOLD)
    return x, x_dot, theta, theta_dot, terminated


def observe_row(x, x_dot, theta, theta_dot) -> tuple[float, float, float, float]:
    """One row's observation as the env returns it (each value rounded to float32)."""
    return _F32.unpack(_F32.pack(x, x_dot, theta, theta_dot))


_step_row_compiled = njit(cache=True, inline="always")(step_row)


@interruptible
@njit(cache=True)
def _step_kernel(cols, actions):
    # step_row on each row of states stored as columns, shape (4, n); the observation (the new
    # state as float32) written in the same pass.
    n = cols.shape[1]
    out = np.empty((4, n))
    terminated = np.empty(n, dtype=np.bool_)
    obs = np.empty((n, 4), dtype=np.float32)
    for i in range(n):
        x, x_dot, theta, theta_dot, terminated[i] = _step_row_compiled(
            cols[0, i], cols[1, i], cols[2, i], cols[3, i], _FORCE[actions[i]])
        out[0, i], out[1, i], out[2, i], out[3, i] = x, x_dot, theta, theta_dot
        obs[i, 0], obs[i, 1], obs[i, 2], obs[i, 3] = x, x_dot, theta, theta_dot
    return out, terminated, obs


def _step_cols(cols: np.ndarray, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # One array layout and dtype per argument, so the kernel is compiled (and cached) once.
    return _step_kernel(np.ascontiguousarray(cols, dtype=np.float64),
                        np.ascontiguousarray(actions, dtype=np.int64))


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
    cols, terminated, _ = _step_cols(_cols(state), action)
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


class CartPolePhysics(RowPhysics):
    """CartPole's :class:`~evorl_deap.envs.rows.RowPhysics`.

    :param sutton_barto_reward: the reference's alternative reward (0 per step, -1 on
        termination) instead of 1 per step.
    """

    n_actions = 2
    default_bounds = (_DEFAULT_LOW, _DEFAULT_HIGH)

    def __init__(self, sutton_barto_reward: bool = False) -> None:
        if not isinstance(sutton_barto_reward, bool):
            raise TypeError(f"sutton_barto_reward must be a bool; got {sutton_barto_reward!r}")
        self.sutton_barto_reward = sutton_barto_reward
        high = np.array(
            [X_THRESHOLD * 2, np.inf, THETA_THRESHOLD * 2, np.inf], dtype=np.float32
        )
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)

    def reset_rows(self, rngs, low=None, high=None):
        return reset_batch(rngs, None, *self.bounds(low, high))

    def vector_reset(self, seed, n):
        """gymnasium's ``CartPoleVectorEnv`` (what ``make_vec_env`` builds for CartPole) draws
        all ``n`` rows from one generator, as one ``(4, n)`` block."""
        rows = reset_batch(np.random.default_rng(seed), n, *self.default_bounds)
        return np.array(rows.T, dtype=np.float64, order="C"), obs_batch(rows)

    def step_cols(self, cols, actions):
        return _step_cols(cols, actions)

    def observe_rows(self, rows):
        return obs_batch(rows)

    def reward(self, terminated):
        if self.sutton_barto_reward:
            return np.where(terminated, -1.0, 0.0)
        return np.ones(terminated.shape)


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
        super().__init__(num_envs, max_episode_steps, CartPolePhysics(sutton_barto_reward))

    @property
    def sutton_barto_reward(self) -> bool:
        """Whether the reference's alternative reward is used."""
        return self.physics.sutton_barto_reward
