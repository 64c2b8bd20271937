"""Tabular Q-learning, the one implementation: many tables stacked into one array.

:class:`StackedQ` holds every member's table as ``q[member, cell, action]`` and applies each
row's semi-MDP update and epsilon-greedy action in one compiled pass over the rows (numba; the
same IEEE operations as :func:`td_update` and ``argmax`` in numpy, so the same tables). Each
member draws from its own ``np.random.default_rng(seed)`` through :class:`MemberUniforms` (one
uniform to decide to explore, one more for the random action), so a member's result depends
only on its own seed and history, never on who else is in the batch.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numba import njit

from evorl_deap.envs.binning import Binning
from evorl_deap.kernels import interruptible
from evorl_deap.learners.base import check_int
from evorl_deap.learners.member import Stack
from evorl_deap.learners.qlearning import QLearner
from evorl_deap.learners.schedule import scheduled_value
from evorl_deap.learners.state import check_shapes

__all__ = ["MemberStream", "MemberUniforms", "StackedQ", "td_update"]


class MemberUniforms:
    """Each member's generator read through a buffer of uniforms in ``[0, 1)``.

    ``Generator.random(k)`` yields the numbers of ``k`` successive ``Generator.random()``
    calls, so :meth:`take` gives member ``i`` exactly the sequence its own scalar calls would.

    :param seeds: one seed per member (``None``: fresh entropy, as ``default_rng(None)``).
    :param block: uniforms drawn per refill.
    """

    def __init__(self, seeds: Sequence[int | None], block: int = 512) -> None:
        check_int("block", block, 1)
        self.block = block
        self.rngs = [np.random.default_rng(s) for s in seeds]
        self._buf = np.empty((len(self.rngs), block))
        for i, g in enumerate(self.rngs):
            self._buf[i] = g.random(block)
        self._pos = np.zeros(len(self.rngs), dtype=np.int64)

    def take(self, members: np.ndarray) -> np.ndarray:
        """The next uniform of each member in ``members`` (distinct member indices)."""
        pos = self._pos[members]
        spent = pos >= self.block
        if spent.any():
            for i in members[spent].tolist():
                self._buf[i] = self.rngs[i].random(self.block)
            pos[spent] = 0
        self._pos[members] = pos + 1
        return self._buf[members, pos]

    def epsilon_greedy(self, q: np.ndarray, members: np.ndarray, cells: np.ndarray,
                       epsilon: np.ndarray) -> np.ndarray:
        """Each row's epsilon-greedy action from ``q[member, cell]`` (``q`` of shape
        ``(members, cells, actions)``): the greedy action (the first of equal values, as
        ``argmax``), replaced, if the member's next uniform is below ``epsilon[member]``, by
        ``int(u * actions)`` for its uniform after that; rows of distinct members.

        One compiled pass over the rows; a member whose buffer may run out in this call (fewer
        than two uniforms left) is served by :meth:`take_one`, which refills it at the same
        point of its stream as :meth:`take` would."""
        members = np.asarray(members, dtype=np.int64)
        cells = np.asarray(cells, dtype=np.int64)
        actions = np.empty(members.size, dtype=np.int64)
        deferred = np.empty(members.size, dtype=np.int64)
        left = _epsilon_greedy(q, members, cells, epsilon, self._buf, self._pos, actions,
                               deferred)
        n_actions = q.shape[2]
        for r in deferred[:left].tolist():
            m = int(members[r])
            action = int(q[m, cells[r]].argmax())
            if self.take_one(m) < epsilon[m]:
                action = int(self.take_one(m) * n_actions)
            actions[r] = action
        return actions

    def take_one(self, member: int) -> float:
        """The next uniform of member ``member``, as :meth:`take` would give it."""
        pos = int(self._pos[member])
        if pos >= self.block:
            self._buf[member] = self.rngs[member].random(self.block)
            pos = 0
        self._pos[member] = pos + 1
        return float(self._buf[member, pos])


class MemberStream:
    """Member ``i``'s uniforms one at a time, as plain floats (a scalar loop's view of
    :class:`MemberUniforms`): the numbers :meth:`MemberUniforms.take` would have given next.
    Once a stream is made, read the member's numbers only through it."""

    def __init__(self, uniforms: MemberUniforms, member: int) -> None:
        self._rng = uniforms.rngs[member]
        self._block = uniforms.block
        pos = int(uniforms._pos[member])
        self._values = uniforms._buf[member, pos:].tolist()
        self._values.reverse()
        uniforms._pos[member] = uniforms.block  # the buffer is now the stream's

    def __call__(self) -> float:
        values = self._values
        if not values:
            values.extend(reversed(self._rng.random(self._block).tolist()))
        return values.pop()


def td_update(old, reward, discount, best, live, lr):
    """The semi-MDP one-step update of ``q[s, a]`` (``old``): ``old + lr * (target - old)``
    with ``target = reward + discount * best * live``, where ``best`` is ``max(q[s'])`` and
    ``live`` is 0.0 after a termination (no bootstrap), else 1.0. Plain floats or arrays
    alike (the same IEEE operations in the same order, so the same results)."""
    return old + lr * (reward + discount * best * live - old)


class StackedQ(Stack):
    """The tables, visit counts, ages and exploration of many tabular Q-learners (build with
    :meth:`~evorl_deap.learners.member.Stack.build`). ``act`` and ``observe`` take cells
    (:meth:`keys` of observations).

    :ivar q: ``(members, cells, actions)`` float64.
    :ivar visits: same shape, the update counts.
    :ivar age: ``(members,)`` lineage ages.
    :ivar epsilon: ``(members,)`` current exploration rates.
    """

    CONFIG = QLearner
    PER_MEMBER = {"q": "q", "visits": "visits", "age": "age", "epsilon": "epsilon"}
    #: A stack member may reuse the cell of the observation object it saw last (binning an
    #: observation costs more than the update): an observation is not changed in place.
    KEY_CACHE = True

    def __init__(self, config: QLearner, binning: Binning, n_actions: int,
                 seeds: Sequence[int | None]) -> None:
        n = len(seeds)
        self.config = config
        self.binning = binning
        self.n_actions = n_actions
        self.gamma = float(config.gamma)
        self.q = np.full((n, binning.n_bins, n_actions), float(config.q_init))
        self.visits = np.zeros_like(self.q)
        self.age = np.zeros(n)
        self.epsilon = np.full(n, self._schedule(0.0))
        self._lr = float(config.learning_rate)
        self._skip = config.rewardless == "skip"
        self._uniforms = MemberUniforms(seeds)

    @classmethod
    def layout(cls, config: QLearner, observation_space, action_space, binning, env_id
               ) -> tuple[Binning, int]:
        """The table's cells and number of actions (:meth:`QLearner.cells`)."""
        return config.cells(observation_space, action_space, binning=binning, env_id=env_id)

    def _schedule(self, age: float) -> float:
        c = self.config
        return scheduled_value(c.epsilon_schedule, c.epsilon, age, c.epsilon_start,
                               c.epsilon_end, c.epsilon_decay_episodes)

    def keys(self, obs: np.ndarray) -> np.ndarray:
        """The cells of a batch of observations: what :meth:`act` and :meth:`observe` take."""
        return self.binning.index_batch(obs)

    def key(self, obs) -> int:
        """The cell of one observation: what :meth:`act_one` and :meth:`observe_one` take."""
        return self.binning.index(obs)

    def act(self, members: np.ndarray, cells: np.ndarray, explore: bool = True) -> np.ndarray:
        """Epsilon-greedy (``explore``; :meth:`MemberUniforms.epsilon_greedy`) or greedy
        actions of each row's member in its cell: the greedy action (the first of equal
        values), replaced, if the member's next uniform is below its epsilon, by
        ``int(u * n_actions)`` for its uniform after that. Exploring rows are of distinct
        members."""
        if explore:
            return self._uniforms.epsilon_greedy(self.q, members, cells, self.epsilon)
        return self.q[members, cells].argmax(axis=1)

    def act_one(self, member: int, cell: int, explore: bool = True) -> int:
        """:meth:`act` of one row, in plain floats (a numpy call per row costs more than the
        arithmetic): the same action from the same draws."""
        action = int(self.q[member, cell].argmax())
        if explore and self._uniforms.take_one(member) < self.epsilon[member]:
            action = int(self._uniforms.take_one(member) * self.n_actions)
        return action

    def observe(self, members: np.ndarray, cells: np.ndarray, actions: np.ndarray,
                rewards: np.ndarray, next_cells: np.ndarray, discounts: np.ndarray,
                terminated: np.ndarray, feedback: np.ndarray) -> None:
        """One semi-MDP transition per row of distinct members: ``q[s, a] += lr * (r +
        discount * max(q[s']) - q[s, a])`` (:func:`td_update`), without the bootstrap after a
        termination; under ``rewardless="skip"`` a row without feedback changes nothing."""
        _observe(self.q, self.visits, np.asarray(members, dtype=np.int64),
                 np.asarray(cells, dtype=np.int64), np.asarray(actions, dtype=np.int64),
                 np.asarray(rewards, dtype=np.float64), np.asarray(next_cells, dtype=np.int64),
                 np.asarray(discounts, dtype=np.float64), np.asarray(terminated, dtype=bool),
                 np.asarray(feedback, dtype=bool), self._skip, self._lr)

    def observe_one(self, member: int, cell: int, action: int, reward: float, next_cell: int,
                    discount: float, terminated: bool, feedback: bool = True) -> None:
        """:meth:`observe` of one row, in plain floats: the same arithmetic
        (:func:`td_update`), so the same table."""
        if self._skip and not feedback:
            return
        q = self.q[member]
        best = max(q[next_cell].tolist())
        q[cell, action] = td_update(float(q[cell, action]), reward, discount, best,
                                    0.0 if terminated else 1.0, self._lr)
        self.visits[member, cell, action] += 1.0

    def stream(self, member: int) -> MemberStream:
        """Member ``member``'s exploration draws for a scalar loop (see :class:`MemberStream`)."""
        return MemberStream(self._uniforms, member)

    def end_episode(self, members: np.ndarray) -> None:
        """One more episode of age for each member in ``members``; exploration follows."""
        self.age[members] += 1.0
        for i in np.asarray(members).tolist():
            self.epsilon[i] = self._schedule(float(self.age[i]))

    def state(self, member: int) -> dict[str, np.ndarray]:
        """Member ``member``'s learned state: ``q``, ``visits`` and the 0-d ``age``."""
        return {
            "q": self.q[member].copy(),
            "visits": self.visits[member].copy(),
            "age": np.array(self.age[member], dtype=np.float64),
        }

    def load(self, member: int, state: Mapping[str, np.ndarray]) -> None:
        """Set member ``member``'s learned state (from :meth:`state`); its exploration
        follows the loaded age.

        :raises ValueError: naming the missing or unexpected keys, or a key and both shapes.
        """
        shape = self.q.shape[1:]
        checked = check_shapes(state, {"q": shape, "visits": shape, "age": ()})
        self.q[member] = checked["q"]
        self.visits[member] = checked["visits"]
        self.age[member] = float(checked["age"])
        self.epsilon[member] = self._schedule(self.age[member])


@interruptible
@njit(cache=True)
def _observe(q, visits, members, cells, actions, rewards, next_cells, discounts, terminated,
             feedback, skip, lr):  # pragma: no cover - compiled
    # StackedQ.observe row by row: max as numpy's (NaN propagates), then td_update's
    # operations in its order (no fused multiply-add).
    n_actions = q.shape[2]
    for r in range(members.shape[0]):
        if skip and not feedback[r]:
            continue
        m, nxt = members[r], next_cells[r]
        best = q[m, nxt, 0]
        for a in range(1, n_actions):
            v = q[m, nxt, a]
            if v > best or v != v:
                best = v
        c, a = cells[r], actions[r]
        live = 0.0 if terminated[r] else 1.0
        old = q[m, c, a]
        q[m, c, a] = old + lr * (rewards[r] + discounts[r] * best * live - old)
        visits[m, c, a] += 1.0


@interruptible
@njit(cache=True)
def _epsilon_greedy(q, members, cells, epsilon, buf, pos, actions, deferred
                    ):  # pragma: no cover - compiled
    # MemberUniforms.epsilon_greedy for the rows whose member has two uniforms left in its
    # buffer; the others' row numbers go to ``deferred`` (their count is returned).
    block, n_actions = buf.shape[1], q.shape[2]
    left = 0
    for r in range(members.shape[0]):
        m = members[r]
        p = pos[m]
        if p + 2 > block:
            deferred[left] = r
            left += 1
            continue
        c = cells[r]
        action, best = 0, q[m, c, 0]
        if best == best:  # argmax: the first maximum, or the first NaN
            for a in range(1, n_actions):
                v = q[m, c, a]
                if v != v:
                    action = a
                    break
                if v > best:
                    action, best = a, v
        if buf[m, p] < epsilon[m]:
            action = int(buf[m, p + 1] * n_actions)
            p += 1
        pos[m] = p + 1
        actions[r] = action
    return left
