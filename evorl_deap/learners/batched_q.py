"""Tabular Q-learning, the one implementation: many tables stacked into one array.

:class:`StackedQ` holds every member's table as ``q[member, cell, action]`` and applies each
row's semi-MDP update and epsilon-greedy action in a handful of numpy calls. Each member draws
from its own ``np.random.default_rng(seed)`` through :class:`MemberUniforms` (one uniform to
decide to explore, one more for the random action), so a member's result depends only on its
own seed and history, never on who else is in the batch.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from evorl_deap.envs.binning import Binning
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
        """Epsilon-greedy (``explore``) or greedy actions of each row's member in its cell:
        the greedy action (the first of equal values), replaced, if the member's next uniform
        is below its epsilon, by ``int(u * n_actions)`` for its uniform after that."""
        actions = self.q[members, cells].argmax(axis=1)
        if explore:
            coin = self._uniforms.take(members)
            wild = coin < self.epsilon[members]
            if wild.any():
                pick = self._uniforms.take(members[wild])
                actions[wild] = (pick * self.n_actions).astype(np.int64)
        return actions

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
        """One semi-MDP transition per row: ``q[s, a] += lr * (r + discount * max(q[s']) -
        q[s, a])``, without the bootstrap after a termination; under ``rewardless="skip"`` a
        row without feedback changes nothing."""
        if self._skip:
            keep = feedback
            if not keep.all():
                members, cells, actions = members[keep], cells[keep], actions[keep]
                rewards, next_cells = rewards[keep], next_cells[keep]
                discounts, terminated = discounts[keep], terminated[keep]
            if members.size == 0:
                return
        best = self.q[members, next_cells].max(axis=1)
        old = self.q[members, cells, actions]
        self.q[members, cells, actions] = td_update(old, rewards, discounts, best,
                                                    1.0 - terminated, self._lr)
        self.visits[members, cells, actions] += 1.0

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
