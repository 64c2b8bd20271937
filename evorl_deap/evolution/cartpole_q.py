"""Tabular CartPole infancies as plain-float loops: the narrow-batch path of the lockstep.

A numpy lockstep pays a fixed number of calls per step however few rows it has, and its
number of steps is that of the longest infancy; one CartPole row in plain Python floats
costs a few microseconds per step instead. :func:`cartpole_q_infancy` runs one member's
infancy that way with exactly the lockstep's results: the physics are
:func:`~evorl_deap.envs.cartpole.step_row` (the function the batched CartPole step is built
from), observations are rounded to float32 as the env returns them, cells are
:meth:`~evorl_deap.envs.Binning.index_values` (the scalar face of the same arithmetic), the
instinct runs its scalar face, and the table, visit counts, age, epsilon and random numbers
are the member's slice of the :class:`~evorl_deap.learners.StackedQ`. The semi-MDP update
is the runner's: a pending transition closes at the next learner decision or at the
episode's end, and under ``rewardless="skip"`` it is dropped if it crossed a rewardless
state.
"""

from __future__ import annotations

import numpy as np

from evorl_deap.envs import CartPolePhysics
from evorl_deap.envs.cartpole import FORCE_MAG, observe_row, step_row
from evorl_deap.learners.batched_q import StackedQ

__all__ = ["cartpole_q_infancy"]


class _ScalarQ:
    """One member's slice of a :class:`StackedQ` as plain floats."""

    def __init__(self, stacked: StackedQ, m: int, env_binning) -> None:
        self.q = stacked.q[m].reshape(-1).tolist()
        self.visits = stacked.visits[m].reshape(-1).tolist()
        self.uniform = stacked.stream(m)
        self.n_actions = stacked.n_actions
        self.gamma = stacked.gamma
        self.lr = float(stacked.config.learning_rate)
        self.skip = stacked.config.rewardless == "skip"
        #: Cells of the table (``None``: the env's cells).
        self.index = None if stacked.binning == env_binning else stacked.binning.index_values

    def write(self, stacked: StackedQ, m: int) -> None:
        shape = stacked.q[m].shape
        stacked.q[m] = np.array(self.q).reshape(shape)
        stacked.visits[m] = np.array(self.visits).reshape(shape)


def cartpole_q_infancy(physics: CartPolePhysics, max_steps: int, instinct, stacked: StackedQ,
                       m: int, env_binning, mask: np.ndarray, rng: np.random.Generator,
                       episodes: int) -> tuple[list[float], int, int]:
    """Member ``m``'s tabular CartPole infancy as a plain Python loop over floats.

    :param physics: CartPole's row physics with its default reward (1 per step).
    :param max_steps: the episodes' truncation limit.
    :param instinct: the member's compiled tree (its ``scalar_tick`` is used).
    :param stacked: the stacked tables; member ``m``'s table, counts and age are updated.
    :param env_binning: the env's cells (those of ``mask``).
    :param mask: the rewardless flag of every env cell.
    :param rng: the member's infancy stream (initial states).
    :param episodes: number of episodes.
    :returns: ``(episode returns, steps, instinct-decided steps)``.

    The same results as the lockstep (see the module docstring).
    """
    table = _ScalarQ(stacked, m, env_binning)
    rewardless = mask.tolist()
    returns = []
    steps = inst_steps = 0
    for _ in range(episodes):
        state = physics.reset_rows([rng])[0].tolist()
        t, claimed = _episode(instinct.scalar_tick, table, float(stacked.epsilon[m]), state,
                              env_binning.index_values, rewardless, max_steps)
        stacked.end_episode(np.array([m]))
        returns.append(float(t))  # CartPole's reward is 1 per step
        steps += t
        inst_steps += claimed
    table.write(stacked, m)
    return returns, steps, inst_steps


def _episode(tick, table: _ScalarQ, eps: float, state, env_index, rewardless,
                        max_steps: int) -> tuple[int, int]:
    """One episode of :func:`cartpole_q_infancy`: ``(steps, instinct-decided steps)``."""
    q, visits, n_actions, uniform = table.q, table.visits, table.n_actions, table.uniform
    gamma, lr, skip, q_index = table.gamma, table.lr, table.skip, table.index
    forces = (-FORCE_MAG, FORCE_MAG)
    x, x_dot, theta, theta_dot = state
    obs = observe_row(x, x_dot, theta, theta_dot)
    base = (env_index(obs) if q_index is None else q_index(obs)) * n_actions
    pending = feedback = False
    p_slot = 0
    acc = disc = 0.0
    t = inst_steps = 0
    while True:
        decision = tick(*obs)
        if decision < 0:
            row = q[base:base + n_actions]
            if pending and (feedback or not skip):
                q[p_slot] += lr * (acc + disc * max(row) - q[p_slot])
                visits[p_slot] += 1.0
                row = q[base:base + n_actions]
            if uniform() < eps:
                action = int(uniform() * n_actions)
            else:
                action = row.index(max(row))
            pending = feedback = True
            p_slot, acc, disc = base + action, 0.0, 1.0
        else:
            action = decision
            inst_steps += 1
        x, x_dot, theta, theta_dot, terminated = step_row(x, x_dot, theta, theta_dot,
                                                          forces[action])
        t += 1
        obs = observe_row(x, x_dot, theta, theta_dot)
        ecell = env_index(obs)
        if pending:
            if rewardless[ecell]:
                feedback = False
            else:
                acc += disc  # reward 1 per step (disc * 1.0 is disc)
            disc *= gamma
        base = (ecell if q_index is None else q_index(obs)) * n_actions
        if terminated or t >= max_steps:
            break
    if pending and (feedback or not skip):
        target = acc if terminated else acc + disc * max(q[base:base + n_actions])
        q[p_slot] += lr * (target - q[p_slot])
        visits[p_slot] += 1.0
    return t, inst_steps
