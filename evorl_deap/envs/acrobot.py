"""Acrobot-v1 dynamics over a batch of states, step for step equal to gymnasium's ``AcrobotEnv``.

The physics are pure module-level functions over arrays (:func:`step_batch`,
:func:`reset_batch`, :func:`obs_batch`), so a population-batched evaluator can step many
environments at once without a ``VectorEnv``; :class:`AcrobotPhysics` is them as a
:class:`~evorl_deap.envs.rows.RowPhysics` and :class:`AcrobotVectorEnv` wraps that as one.

The one idea: the step is one numba kernel that runs the reference's ``step`` on each row,
expression for expression in the reference's order (numba, like Python, evaluates left to
right and folds constant factors exactly; it never reassociates without ``fastmath``),
because the acrobot is chaotic and a reassociated sum would drift from the reference after a
few hundred steps. Two details keep it bit for bit: squares go through libm's ``pow`` as the
reference's numpy scalars do (the exponent reaches the kernel at run time, so LLVM cannot turn
``pow(x, 2.0)`` into ``x * x``, which is an ulp off for about one value in a thousand), and
numba's ``cos`` / ``sin`` are libm's, as numpy's float64 ones are. Those libm calls (12 ``pow``
and about 15 ``cos`` / ``sin`` / ``sincos`` per row and step) are nearly the kernel's whole
cost, ``pow`` alone about half.
The kernels are compiled on first use and cached beside this module (``cache=True``).
The reference's defaults are the only supported ones: ``dt = 0.2``, fourth-order Runge-Kutta,
no torque noise; the ``book_or_nips`` dynamics switch is supported.

A state row is ``(theta1, theta2, dtheta1, dtheta2)`` in float64, as in ``AcrobotEnv.state``.
"""

from __future__ import annotations

from collections.abc import Sequence
from math import cos, pi, sin

import numpy as np
from gymnasium import spaces
from numba import njit

from evorl_deap.envs.rows import RowPhysics
from evorl_deap.envs.vector import BatchedVectorEnv
from evorl_deap.kernels import interruptible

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

_DEFAULT_LOW, _DEFAULT_HIGH = -0.1, 0.1
# The exponent of every squared variable. It reaches the kernels as an argument so that LLVM
# cannot rewrite pow(x, 2.0) as x * x: the reference squares numpy scalars, which calls libm's
# pow(), and x * x differs from that by an ulp for about one value in a thousand.
_TWO = 2.0


@njit(cache=True, inline="always")
def _dsdt(theta1, theta2, dtheta1, dtheta2, a, book, two):
    # AcrobotEnv._dsdt, expression for expression (Python's left-to-right evaluation order
    # is kept; numba folds the constant factors exactly as Python would).
    m1 = LINK_MASS_1
    m2 = LINK_MASS_2
    l1 = LINK_LENGTH_1
    lc1 = LINK_COM_POS_1
    lc2 = LINK_COM_POS_2
    I1 = LINK_MOI
    I2 = LINK_MOI
    g = GRAVITY
    d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * cos(theta2)) + I1 + I2
    d2 = m2 * (lc2**2 + l1 * lc2 * cos(theta2)) + I2
    phi2 = m2 * lc2 * g * cos(theta1 + theta2 - pi / 2.0)
    phi1 = (
        -m2 * l1 * lc2 * dtheta2**two * sin(theta2)
        - 2 * m2 * l1 * lc2 * dtheta2 * dtheta1 * sin(theta2)
        + (m1 * lc1 + m2 * l1) * g * cos(theta1 - pi / 2)
        + phi2
    )
    if book:
        ddtheta2 = (
            a + d2 / d1 * phi1 - m2 * l1 * lc2 * dtheta1**two * sin(theta2) - phi2
        ) / (m2 * lc2**2 + I2 - d2**two / d1)
    else:
        ddtheta2 = (a + d2 / d1 * phi1 - phi2) / (m2 * lc2**2 + I2 - d2**two / d1)
    ddtheta1 = -(d2 * ddtheta2 + phi1) / d1
    return dtheta1, dtheta2, ddtheta1, ddtheta2


@njit(cache=True, inline="always")
def _wrap(x):
    # The reference's wrap(x, -pi, pi): repeated subtraction (addition) of its range.
    diff = pi - (-pi)
    while x > pi:
        x = x - diff
    while x < -pi:
        x = x + diff
    return x


@njit(cache=True, inline="always")
def _observe(cols, i, obs, j):
    # Row i's _get_ob into obs[j] (float64 trigonometry, cast to float32 as the reference).
    obs[j, 0] = cos(cols[0, i])
    obs[j, 1] = sin(cols[0, i])
    obs[j, 2] = cos(cols[1, i])
    obs[j, 3] = sin(cols[1, i])
    obs[j, 4] = cols[2, i]
    obs[j, 5] = cols[3, i]


@njit(cache=True, inline="always")
def _terminal(theta1, theta2):
    return -cos(theta1) - cos(theta2 + theta1) > 1.0


@interruptible
@njit(cache=True)
def _step_kernel(cols, actions, book, two):
    # One reference step per row: rk4 over [0, DT] on the torque-augmented state (whose
    # torque derivative is 0, so the torque stays exact), wrap, bound, terminal, observation.
    n = cols.shape[1]
    out = np.empty((4, n))
    terminated = np.empty(n, dtype=np.bool_)
    obs = np.empty((n, 6), dtype=np.float32)
    dt = DT - 0
    dt2 = dt / 2.0
    for i in range(n):
        a = AVAIL_TORQUE[actions[i]]
        y0, y1, y2, y3 = cols[0, i], cols[1, i], cols[2, i], cols[3, i]
        k10, k11, k12, k13 = _dsdt(y0, y1, y2, y3, a, book, two)
        k20, k21, k22, k23 = _dsdt(y0 + dt2 * k10, y1 + dt2 * k11, y2 + dt2 * k12,
                                   y3 + dt2 * k13, a, book, two)
        k30, k31, k32, k33 = _dsdt(y0 + dt2 * k20, y1 + dt2 * k21, y2 + dt2 * k22,
                                   y3 + dt2 * k23, a, book, two)
        k40, k41, k42, k43 = _dsdt(y0 + dt * k30, y1 + dt * k31, y2 + dt * k32,
                                   y3 + dt * k33, a, book, two)
        out[0, i] = _wrap(y0 + dt / 6.0 * (k10 + 2 * k20 + 2 * k30 + k40))
        out[1, i] = _wrap(y1 + dt / 6.0 * (k11 + 2 * k21 + 2 * k31 + k41))
        out[2, i] = min(max(y2 + dt / 6.0 * (k12 + 2 * k22 + 2 * k32 + k42), -MAX_VEL_1),
                        MAX_VEL_1)
        out[3, i] = min(max(y3 + dt / 6.0 * (k13 + 2 * k23 + 2 * k33 + k43), -MAX_VEL_2),
                        MAX_VEL_2)
        terminated[i] = _terminal(out[0, i], out[1, i])
        _observe(out, i, obs, i)
    return out, terminated, obs


@interruptible
@njit(cache=True)
def _terminal_kernel(cols):
    n = cols.shape[1]
    terminated = np.empty(n, dtype=np.bool_)
    for i in range(n):
        terminated[i] = _terminal(cols[0, i], cols[1, i])
    return terminated


@interruptible
@njit(cache=True)
def _observe_kernel(cols):
    n = cols.shape[1]
    obs = np.empty((n, 6), dtype=np.float32)
    for i in range(n):
        _observe(cols, i, obs, i)
    return obs


def _check_book_or_nips(book_or_nips: str) -> bool:
    if book_or_nips not in ("book", "nips"):
        raise ValueError(f"book_or_nips must be 'book' or 'nips'; got {book_or_nips!r}")
    return book_or_nips == "book"


def _step_cols(cols: np.ndarray, actions: np.ndarray, book: bool):
    # One array layout and dtype per argument, so the kernel is compiled (and cached) once.
    return _step_kernel(np.ascontiguousarray(cols, dtype=np.float64),
                        np.ascontiguousarray(actions, dtype=np.int64), book, _TWO)


def _cols(state: np.ndarray) -> np.ndarray:
    state = np.asarray(state, dtype=np.float64)
    if state.ndim != 2 or state.shape[1] != 4:
        raise ValueError(f"state must have shape (n, 4); got {state.shape}")
    return np.array(state.T, order="C")


def terminal_batch(state: np.ndarray) -> np.ndarray:
    """``True`` where the free end is above the target height (the reference's ``_terminal``).

    :param state: states, shape ``(n, 4)``.
    """
    return _terminal_kernel(_cols(state))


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
    cols, terminated, _ = _step_cols(_cols(state), action, _check_book_or_nips(book_or_nips))
    return cols.T.copy(), terminated


def obs_batch(state: np.ndarray) -> np.ndarray:
    """Observations ``(cos t1, sin t1, cos t2, sin t2, dt1, dt2)`` as float32, shape ``(n, 6)``.

    As in the reference, the trigonometry runs in the state's precision: float32 for the
    states :func:`reset_batch` returns (the reference's reset state is float32), float64 for
    stepped states.

    :param state: states, shape ``(n, 4)``.
    """
    state = np.asarray(state)
    if state.dtype != np.float32:
        return _observe_kernel(_cols(state))
    # numpy's float32 cos and sin (the reference's), not libm's cosf and sinf.
    angles = np.array(state[:, :2].T, order="C")
    obs = np.empty((state.shape[0], 6), dtype=np.float32)
    obs[:, 0:4:2] = np.cos(angles).T
    obs[:, 1:4:2] = np.sin(angles).T
    obs[:, 4:] = state[:, 2:]
    return obs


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
        return _step_cols(cols, actions, self._book)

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
