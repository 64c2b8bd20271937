"""Live learners: the :class:`Learner` protocol, stacks of learners (:class:`Stack`, the one
implementation of each algorithm), and one live learner as member 0 of a stack of one
(:class:`StackMember`: the scalar face that :func:`~evorl_deap.learners.run_episode`, RL-only
runs and policies use, one observation and one transition at a time). So one learner and a
member of a population follow the same update rules, schedules and random draws by
construction.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

__all__ = ["Learner", "Stack", "StackMember"]

_ONE = np.zeros(1, dtype=np.int64)


@runtime_checkable
class Learner(Protocol):
    """What the runner and the evolution loop need from a live learner."""

    config: Any

    def act(self, obs: Any, explore: bool = True) -> int:
        """One action for ``obs``; exploratory if ``explore`` (infancy), else greedy."""
        ...

    def act_batch(self, obs2d: np.ndarray) -> np.ndarray:
        """Greedy actions for a batch of observations, int64 of shape ``(n,)``."""
        ...

    def observe(self, obs: Any, action: int, reward: float, next_obs: Any, discount: float,
                terminated: bool, feedback: bool = True) -> None:
        """One semi-MDP transition (see :mod:`evorl_deap.learners.runner`);
        ``feedback=False`` if any of its env steps landed in a rewardless state."""
        ...

    def end_episode(self) -> None:
        """Called after each training episode: advances the age and the schedules."""
        ...

    def finish(self) -> None:
        """Called at the end of training (an infancy): flush pending updates."""
        ...

    def get_state(self) -> dict[str, np.ndarray]:
        """The inheritable learned state: plain CPU numpy arrays, including ``"age"``."""
        ...

    def set_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Load a state from :meth:`get_state` (ValueError on wrong keys or shapes)."""
        ...


class Stack:
    """What every stack of learners shares: :meth:`build` from a config and one optional
    learned state per member. Its methods take ``members``, an int array of member indices
    (one per row; distinct except in greedy ``act``), and per-row arrays aligned with it.
    A stack class defines ``layout`` (a classmethod: what its constructor takes between
    ``config`` and ``seeds``, from the config and the spaces) and ``load(member, state)``."""

    #: The config class the stack is built from.
    CONFIG: ClassVar[type]
    #: What :class:`StackMember` reads of its member: its name there and the per-member
    #: array (or method of the member) here.
    PER_MEMBER: ClassVar[dict[str, str]]

    @classmethod
    def build(cls, config: Any, observation_space, action_space,
              states: Sequence[Mapping[str, np.ndarray] | None], seeds: Sequence[int | None], *,
              binning=None, env_id: str | None = None) -> Stack:
        """Stack one learner per entry of ``states`` (``None``: a fresh one), member ``i``
        drawing its initial weights and its random numbers from ``seeds[i]``.

        :param binning: the environment's (rewardless) binning, for a table's cells (see
            :meth:`QLearner.cells <evorl_deap.learners.QLearner.cells>`).
        :param env_id: used for a table's documented default bins and ranges when ``binning``
            is None.
        :raises TypeError: if ``config`` is not of the stack's config class.
        :raises ValueError: if the lengths differ or are 0, or a state does not fit (see the
            stack's ``load``).
        """
        if not isinstance(config, cls.CONFIG):
            raise TypeError(f"config must be a {cls.CONFIG.__name__}; got "
                            f"{type(config).__name__}")
        if len(states) != len(seeds) or len(seeds) == 0:
            raise ValueError(f"states and seeds must have one entry per member (>= 1); got "
                             f"{len(states)} and {len(seeds)}")
        layout = cls.layout(config, observation_space, action_space, binning, env_id)
        stack = cls(config, *layout, seeds)
        for i, state in enumerate(states):
            if state is not None:
                stack.load(i, state)
        return stack

    def finish(self, members: np.ndarray) -> None:
        """The end of training (an infancy) for ``members``: nothing is pending unless the
        algorithm trains on batches of transitions (PPO)."""


class StackMember(Learner):
    """Member 0 of a stack of one learner, one observation at a time (the :class:`Learner`
    protocol, whose docstrings say what each method does).

    Besides ``config`` and the protocol's methods it reads out the member's entries of the
    stack's per-member arrays under the names the stack's ``PER_MEMBER`` lists (for example
    ``epsilon``, ``age``, ``transitions``, ``grad_steps``; ``q`` for a table), and its shared
    attributes (``binning``, ``n_actions``, ...). :attr:`stack` is the stack itself.
    """

    def __init__(self, stack: Any) -> None:
        self.stack = stack
        # One-slot cache of the last observation's key where the stack asks for it: the
        # runner passes the same observation object to observe() as next_obs and then to
        # act(), so each step turns one observation into a key only.
        self._cache = bool(getattr(stack, "KEY_CACHE", False))
        self._last_obs: object = None
        self._last_key: Any = None

    @property
    def config(self) -> Any:
        """The learner's config."""
        return self.stack.config

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_") or name == "stack":
            raise AttributeError(name)
        stack = self.stack
        field = type(stack).PER_MEMBER.get(name)
        if field is None:
            return getattr(stack, name)
        value = getattr(stack, field)
        value = value(0) if callable(value) else value[0]
        return value.item() if isinstance(value, np.generic) else value

    def _key(self, obs):
        if not self._cache:
            return self.stack.key(obs)
        if obs is not self._last_obs:
            self._last_key = self.stack.key(obs)
            self._last_obs = obs
        return self._last_key

    def act(self, obs, explore: bool = True) -> int:
        return self.stack.act_one(0, self._key(obs), explore)

    def act_batch(self, obs2d: np.ndarray) -> np.ndarray:
        keys = self.stack.keys(obs2d)
        return self.stack.act(np.zeros(len(keys), dtype=np.int64), keys, False).astype(np.int64)

    def observe(self, obs, action, reward, next_obs, discount, terminated,
                feedback=True) -> None:
        self.stack.observe_one(0, self._key(obs), int(action), float(reward),
                               self._key(next_obs), float(discount), bool(terminated),
                               bool(feedback))

    def end_episode(self) -> None:
        self.stack.end_episode(_ONE)

    def finish(self) -> None:
        self.stack.finish(_ONE)

    def get_state(self) -> dict[str, np.ndarray]:
        return self.stack.state(0)

    def set_state(self, state: Mapping[str, np.ndarray]) -> None:
        self.stack.load(0, state)
