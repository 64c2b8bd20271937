"""Acrobot-v1 dynamics over a batch of states, step for step equal to gymnasium's ``AcrobotEnv``.

The physics are pure module-level functions over arrays (:func:`step_batch`,
:func:`reset_batch`, :func:`obs_batch`), so a population-batched evaluator can step many
environments at once without a ``VectorEnv``; :class:`AcrobotPhysics` is them as a
:class:`~evorl_deap.envs.rows.RowPhysics` and :class:`AcrobotVectorEnv` wraps that as one.

The one idea: every expression keeps the reference's operation order (constant
sub-expressions are folded exactly as Python folds them left to right), because the acrobot
is chaotic and a reassociated sum would drift from the reference after a few hundred steps.
The reference's defaults are the only supported ones: ``dt = 0.2``, fourth-order Runge-Kutta,
no torque noise; the ``book_or_nips`` dynamics switch is supported.

A state row is ``(theta1, theta2, dtheta1, dtheta2)`` in float64, as in ``AcrobotEnv.state``.
"""

from __future__ import annotations

from collections.abc import Sequence
from math import pi

import numpy as np
from gymnasium import spaces

from evorl_deap.envs.rows import RowPhysics
from evorl_deap.envs.vector import BatchedVectorEnv

__all__ = [
    "AVAIL_TORQUE",
    "AcrobotPhysics",
    "AcrobotVectorEnv",
    "DT",
    "MAX_VEL_1",
    "MAX_VEL_2",
    "obs_batch",
    "reset_batch",
    "step_batch",
    "terminal_batch",
]

DT = 0.2
LINK_LENGTH_1 = 1.0
LINK_LENGTH_2 = 1.0
LINK_MASS_1 = 1.0
LINK_MASS_2 = 1.0
LINK_COM_POS_1 = 0.5
LINK_COM_POS_2 = 0.5
LINK_MOI = 1.0
MAX_VEL_1 = 4 * pi
MAX_VEL_2 = 9 * pi
GRAVITY = 9.8
#: Torque of actions 0, 1, 2.
AVAIL_TORQUE = np.array([-1.0, 0.0, 1.0])

# Constant sub-expressions of AcrobotEnv._dsdt, each folded in the reference's own order.
_D1_A = LINK_MASS_1 * LINK_COM_POS_1**2
_D1_B = LINK_LENGTH_1**2 + LINK_COM_POS_2**2
_D2_A = LINK_COM_POS_2**2
_D2_B = LINK_LENGTH_1 * LINK_COM_POS_2
# Row-stacked forms of d1 and d2: (1.0 | D2B) * cos2, then + (B | D2A), then + (A | I2).
_D_MUL = np.array([[1.0], [_D2_B]])
_D_ADD1 = np.array([[_D1_B], [_D2_A]])
_D_ADD2 = np.array([[_D1_A], [LINK_MOI]])
_PHI2_K = LINK_MASS_2 * LINK_COM_POS_2 * GRAVITY
_PHI1_K1 = -LINK_MASS_2 * LINK_LENGTH_1 * LINK_COM_POS_2
_PHI1_K3 = (LINK_MASS_1 * LINK_COM_POS_1 + LINK_MASS_2 * LINK_LENGTH_1) * GRAVITY
_DD2_K = LINK_MASS_2 * LINK_LENGTH_1 * LINK_COM_POS_2
_DD2_DEN = LINK_MASS_2 * LINK_COM_POS_2**2 + LINK_MOI
_SQ_K = np.array([[_DD2_K], [_PHI1_K1]])
_VEL_LOW = np.array([[-MAX_VEL_1], [-MAX_VEL_2]])
_VEL_HIGH = np.array([[MAX_VEL_1], [MAX_VEL_2]])
_HALF_PI = pi / 2.0
# rk4 over t = [0, DT], as the reference computes its step sizes.
_H = DT - 0
_H2 = _H / 2.0
_H6 = _H / 6.0
_TWO_PI = pi - (-pi)

_DEFAULT_LOW, _DEFAULT_HIGH = -0.1, 0.1


def _sq(x: np.ndarray) -> np.ndarray:
    # The reference squares numpy scalars, which calls libm pow(); x * x can differ by an ulp.
    return np.float_power(x, 2.0)


def _dsdt(y: np.ndarray, torque: np.ndarray, book: bool) -> np.ndarray:
    # y has shape (4, n). Elementwise this is the reference's arithmetic, operation for
    # operation; rows that share an operation are stacked into one numpy call, and factors that
    # are exactly 1.0 in the reference (LINK_MASS_2, 2 * l1 * lc2) are left out.
    theta1, theta2, dtheta1, dtheta2 = y
    n = y.shape[1]
    angles = np.empty((3, n))
    angles[0] = theta2
    np.subtract(np.add(theta1, theta2, out=angles[1]), _HALF_PI, out=angles[1])
    np.subtract(theta1, _HALF_PI, out=angles[2])
    cos2, cos12, cos1 = np.cos(angles)
    sin2 = np.sin(theta2)
    # d1 = ((A + (B + cos2)) + I1) + I2 and d2 = (D2A + D2B * cos2) + I2, as two rows.
    d = _D_MUL * cos2
    d += _D_ADD1
    d += _D_ADD2
    d[0] += LINK_MOI
    d[0] += LINK_MOI
    d1, d2 = d
    # (DD2_K * dtheta1**2) * sin2 and (PHI1_K1 * dtheta2**2) * sin2, as two rows.
    sq = _sq(y[2:4])
    sq *= _SQ_K
    sq *= sin2
    t_dd2, t_phi1 = sq
    phi2 = _PHI2_K * cos12
    phi1 = t_phi1 - dtheta2 * dtheta1 * sin2 + _PHI1_K3 * cos1 + phi2
    if book:
        num = torque + d2 / d1 * phi1 - t_dd2 - phi2
    else:
        num = torque + d2 / d1 * phi1 - phi2
    out = np.empty_like(y)
    out[0:2] = y[2:4]
    ddtheta2 = np.divide(num, _DD2_DEN - _sq(d2) / d1, out=out[3])
    np.divide(-(d2 * ddtheta2 + phi1), d1, out=out[2])
    return out


def _wrap(x: np.ndarray) -> np.ndarray:
    # The reference subtracts (adds) 2 pi repeatedly; repeated subtraction is kept for equality.
    over = x > pi
    while over.any():
        x = np.where(over, x - _TWO_PI, x)
        over = x > pi
    under = x < -pi
    while under.any():
        x = np.where(under, x + _TWO_PI, x)
        under = x < -pi
    return x


def _check_book_or_nips(book_or_nips: str) -> bool:
    if book_or_nips not in ("book", "nips"):
        raise ValueError(f"book_or_nips must be 'book' or 'nips'; got {book_or_nips!r}")
    return book_or_nips == "book"


def _step_cols(y: np.ndarray, action: np.ndarray, book: bool) -> np.ndarray:
    """The reference's ``step`` on states stored as columns, shape ``(4, n)``."""
    torque = AVAIL_TORQUE[action]
    k1 = _dsdt(y, torque, book)
    k2 = _dsdt(y + _H2 * k1, torque, book)
    k3 = _dsdt(y + _H2 * k2, torque, book)
    k4 = _dsdt(y + _H * k3, torque, book)
    k2 *= 2
    k3 *= 2
    k1 += k2
    k1 += k3
    k1 += k4
    k1 *= _H6
    y = y + k1
    if np.abs(y[:2]).max() > pi:
        y[0] = _wrap(y[0])
        y[1] = _wrap(y[1])
    vel = y[2:4]
    np.minimum(np.maximum(vel, _VEL_LOW, out=vel), _VEL_HIGH, out=vel)
    return y


def _trig_cols(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # cos of (theta1, theta2, theta2 + theta1) and sin of (theta1, theta2), shared by the
    # observation and the terminal test.
    angles = np.empty((3, y.shape[1]))
    angles[:2] = y[:2]
    np.add(y[1], y[0], out=angles[2])
    return np.cos(angles), np.sin(y[:2])


def _terminal_from_cos(cos: np.ndarray) -> np.ndarray:
    return -cos[0] - cos[2] > 1.0


def _obs_from_trig(y: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
    obs = np.empty((y.shape[1], 6), dtype=np.float32)
    obs[:, 0] = cos[0]
    obs[:, 1] = sin[0]
    obs[:, 2] = cos[1]
    obs[:, 3] = sin[1]
    obs[:, 4:] = y[2:].T
    return obs


def _cols(state: np.ndarray) -> np.ndarray:
    state = np.asarray(state, dtype=np.float64)
    if state.ndim != 2 or state.shape[1] != 4:
        raise ValueError(f"state must have shape (n, 4); got {state.shape}")
    return np.array(state.T, order="C")


def terminal_batch(state: np.ndarray) -> np.ndarray:
    """``True`` where the free end is above the target height (the reference's ``_terminal``).

    :param state: states, shape ``(n, 4)``.
    """
    return _terminal_from_cos(_trig_cols(_cols(state))[0])


def step_batch(
    state: np.ndarray, action: np.ndarray, book_or_nips: str = "book"
) -> tuple[np.ndarray, np.ndarray]:
    """One Acrobot step for every row: rk4 over ``DT``, angles wrapped, velocities bounded.

    :param state: states, shape ``(n, 4)``, float64.
    :param action: actions in ``{0, 1, 2}``, shape ``(n,)`` (not checked here; the vector env
        checks them).
    :param book_or_nips: the reference's dynamics switch (``"book"`` is gymnasium's default).
    :returns: ``(new_state, terminated)``, shapes ``(n, 4)`` and ``(n,)``.
    """
    y = _step_cols(_cols(state), np.asarray(action), _check_book_or_nips(book_or_nips))
    return y.T.copy(), _terminal_from_cos(_trig_cols(y)[0])


def obs_batch(state: np.ndarray) -> np.ndarray:
    """Observations ``(cos t1, sin t1, cos t2, sin t2, dt1, dt2)`` as float32, shape ``(n, 6)``.

    As in the reference, the trigonometry runs in the state's precision: float32 for the
    states :func:`reset_batch` returns (the reference's reset state is float32), float64 for
    stepped states.

    :param state: states, shape ``(n, 4)``.
    """
    if np.asarray(state).dtype == np.float32:
        y = np.array(np.asarray(state).T, order="C")
        return _obs_from_trig(y, np.cos(y[:2]), np.sin(y[:2]))
    y = _cols(state)
    cos, sin = _trig_cols(y)
    return _obs_from_trig(y, cos, sin)


def reset_batch(
    rng: np.random.Generator | Sequence[np.random.Generator],
    n: int | None = None,
    low: float = _DEFAULT_LOW,
    high: float = _DEFAULT_HIGH,
) -> np.ndarray:
    """Initial states drawn as ``AcrobotEnv.reset`` draws them (uniform, as float32).

    :param rng: one generator for all ``n`` rows, or one generator per row (row ``i`` then
        equals a reference env whose ``np_random`` is ``rng[i]``).
    :param n: number of rows; required with a single generator.
    :param low: lower bound of every state variable.
    :param high: upper bound of every state variable.
    :returns: states, shape ``(n, 4)``, float32 (:func:`step_batch` computes in float64).
    """
    if isinstance(rng, np.random.Generator):
        if n is None:
            raise ValueError("n is required when rng is a single Generator")
        return rng.uniform(low=low, high=high, size=(n, 4)).astype(np.float32)
    rows = [g.uniform(low=low, high=high, size=(4,)).astype(np.float32) for g in rng]
    return np.array(rows, dtype=np.float32).reshape(len(rows), 4)


class AcrobotPhysics(RowPhysics):
    """Acrobot-v1's :class:`~evorl_deap.envs.rows.RowPhysics`.

    :param book_or_nips: the reference's dynamics switch.
    """

    n_actions = 3
    default_bounds = (_DEFAULT_LOW, _DEFAULT_HIGH)

    def __init__(self, book_or_nips: str = "book") -> None:
        self._book = _check_book_or_nips(book_or_nips)
        self.book_or_nips = book_or_nips
        high = np.array([1.0, 1.0, 1.0, 1.0, MAX_VEL_1, MAX_VEL_2], dtype=np.float32)
        self.observation_space = spaces.Box(low=-high, high=high, dtype=np.float32)

    def reset_rows(self, rngs, low=None, high=None):
        return reset_batch(rngs, None, *self.bounds(low, high))

    def step_cols(self, cols, actions):
        cols = _step_cols(cols, actions, self._book)
        cos, sin = _trig_cols(cols)
        return cols, _terminal_from_cos(cos), _obs_from_trig(cols, cos, sin)

    def observe_rows(self, rows):
        return obs_batch(rows)

    def reward(self, terminated):
        return np.where(terminated, 0.0, -1.0)


class AcrobotVectorEnv(BatchedVectorEnv):
    """``num_envs`` Acrobot-v1 environments stepped as one numpy batch.

    Same spaces, rewards (-1 per step, 0 on reaching the goal), terminations and truncation
    (at ``max_episode_steps``) as ``gym.make("Acrobot-v1")``. Autoreset follows gymnasium's
    ``NEXT_STEP`` mode: see :class:`~evorl_deap.envs.vector.BatchedVectorEnv`.

    :param num_envs: number of rows (>= 1).
    :param max_episode_steps: truncation limit (Acrobot-v1 registers 500).
    :param book_or_nips: the reference's dynamics switch.
    """

    def __init__(
        self, num_envs: int = 1, max_episode_steps: int = 500, book_or_nips: str = "book"
    ) -> None:
        super().__init__(num_envs, max_episode_steps, AcrobotPhysics(book_or_nips))

    @property
    def book_or_nips(self) -> str:
        """The dynamics variant, ``"book"`` or ``"nips"``."""
        return self.physics.book_or_nips
