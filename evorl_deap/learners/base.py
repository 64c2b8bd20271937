"""The config every learner's config derives from, and the checks of its fields.

A learner is built from a small frozen config and an environment's spaces, and sees the world
as a semi-MDP (:mod:`evorl_deap.learners.runner` explains the transitions ``observe`` takes).
The learned behaviour is a flat ``dict`` of numpy arrays (plus a 0-d ``"age"``), which is
what the mate averages and the mutation perturbs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces

from evorl_deap.envs.binning import Binning
from evorl_deap.learners.member import StackMember
from evorl_deap.learners.state import average_arrays, merge_replays

__all__ = ["LearnerConfig"]

REWARDLESS_MODES = ("skip", "zero")
SCHEDULES = ("constant", "age")
#: ``obs_encoding`` values of the network learners: ``"auto"`` picks ``"one_hot"`` for a
#: ``Discrete`` observation space and ``"none"`` (flatten) for a ``Box``.
OBS_ENCODINGS = ("auto", "none", "one_hot")


def check_choice(name: str, value: object, allowed: Sequence[str]) -> None:
    """Raise ValueError unless ``value`` is one of ``allowed``."""
    if value not in allowed:
        raise ValueError(f"{name} must be one of {list(allowed)}; got {value!r}")


def check_positive(name: str, value: float, *, allow_zero: bool = False) -> None:
    """Raise ValueError unless ``value`` is a number > 0 (or >= 0 if ``allow_zero``)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number; got {type(value).__name__}")
    if not np.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}; got {value!r}")


def check_int(name: str, value: object, minimum: int) -> None:
    """Raise ValueError unless ``value`` is an int (not a bool) >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}; got {value!r}")


def check_bool(name: str, value: object) -> None:
    """Raise TypeError unless ``value`` is ``True`` or ``False``."""
    if not isinstance(value, bool):
        raise TypeError(f"{name} must be True or False; got {value!r}")


def check_hidden(hidden) -> None:
    """Raise ValueError unless ``hidden`` is a tuple of layer sizes (ints >= 1)."""
    if not isinstance(hidden, tuple) or not all(
        isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in hidden
    ):
        raise ValueError(f"hidden must be a tuple of ints >= 1; got {hidden!r}")


def check_unit(name: str, value: float) -> None:
    """Raise ValueError unless ``0 <= value <= 1``."""
    check_positive(name, value, allow_zero=True)
    if value > 1:
        raise ValueError(f"{name} must be in [0, 1]; got {value!r}")


@dataclass(frozen=True)
class LearnerConfig:
    """The fields every learner config has (``QLearner``, ``DQNLearner``, ``PPOLearner``
    derive from it and set their own defaults), validated once here, and what the three
    share: :meth:`build`, the mate's :meth:`average` and the mutation's
    :meth:`perturb`."""

    #: The ``merge`` rules :meth:`average` knows.
    MERGES: ClassVar[tuple[str, ...]] = ("mean",)
    #: Key prefixes of the learnable arrays of a state, the ones :meth:`perturb` changes.
    LEARNABLE: ClassVar[tuple[str, ...]] = ()
    #: How many ``replay.*`` rows (stored transitions) a learned state carries at most.
    inherited_replay: ClassVar[int] = 0

    #: Discount per environment step.
    gamma: float = 0.99
    #: Step size: of the tabular update, or Adam's for the networks (initial value if annealed).
    learning_rate: float = 1e-3
    #: ``"skip"``: transitions without feedback are not used (not stored); ``"zero"``: used
    #: with the reward the environment gave (0.0 in a rewardless state).
    rewardless: str = "skip"
    #: Default standard deviation of ``perturb``'s noise (on the Q entries, in reward units;
    #: on the acting networks' weights).
    perturb_sigma: float = 0.02

    def __post_init__(self) -> None:
        check_unit("gamma", self.gamma)
        check_positive("learning_rate", self.learning_rate)
        check_choice("rewardless", self.rewardless, REWARDLESS_MODES)
        check_positive("perturb_sigma", self.perturb_sigma, allow_zero=True)

    def stack_type(self) -> type:
        """The stacked implementation of the config's algorithm, which :meth:`build` uses."""
        raise NotImplementedError(f"{type(self).__name__} must define build() or stack_type()")

    def build(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        *,
        seed: int | None = None,
        binning: Binning | None = None,
        env_id: str | None = None,
    ) -> StackMember:
        """A live learner for these spaces: a stack of one (:meth:`stack_type`) seen through
        :class:`~evorl_deap.learners.StackMember`.

        :param seed: seeds the learner's own random generators (numpy's, and torch's for the
            networks' initial weights).
        :param binning: the environment's (rewardless) binning; a table's cells default to it
            (see :meth:`QLearner.cells <evorl_deap.learners.QLearner.cells>`), the network
            learners ignore it.
        :param env_id: used for a table's documented default bins and ranges when ``binning``
            is None (the network learners ignore it).
        """
        return StackMember(self.stack_type().build(
            self, observation_space, action_space, [None], [seed], binning=binning,
            env_id=env_id))

    def average(self, states: Sequence[Mapping[str, np.ndarray]], merge: str = "mean") -> dict:
        """Merge parents' states into a child's (the mate): ``"mean"`` is the element-wise
        mean of every array (the paper's), except the ``replay.*`` rows, which
        :func:`merge_replays` merges up to :attr:`inherited_replay`."""
        check_choice("merge", merge, self.MERGES)
        if isinstance(states, Mapping) or len(states) == 0:
            raise ValueError("states must be a non-empty sequence of state dicts")
        rows = merge_replays(states, self.inherited_replay)
        out = average_arrays([{k: v for k, v in s.items() if not k.startswith("replay.")}
                              for s in states])
        out.update(rows)
        return out

    def perturb(self, state: Mapping[str, np.ndarray], rng: np.random.Generator, indpb: float,
                sigma: float | None = None) -> dict:
        """A new state with N(0, sigma) noise on each element of the learnable arrays (keys
        starting with one of :attr:`LEARNABLE`) with probability ``indpb``; everything else
        (visits, age, moments, target network, replay) is copied unchanged. ``sigma``
        defaults to ``perturb_sigma``.

        :raises ValueError: if ``state`` has no learnable array.
        """
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator; got {type(rng).__name__}")
        sigma = self.perturb_sigma if sigma is None else sigma
        check_unit("indpb", indpb)
        check_positive("sigma", sigma, allow_zero=True)
        keys = [k for k in state if k.startswith(self.LEARNABLE)]
        if not keys:
            raise ValueError(f"state has no key starting with {list(self.LEARNABLE)}; keys "
                             f"are {sorted(state)}")
        out = {k: np.array(v, copy=True) for k, v in state.items()}
        for k in keys:
            arr = out[k]
            mask = rng.random(arr.shape) < indpb
            noise = rng.normal(0.0, sigma, size=arr.shape)
            out[k] = np.where(mask, arr + noise, arr).astype(arr.dtype)
        return out


def check_network(config: Any) -> None:
    """Validate the fields the network learners' configs share: ``hidden``,
    ``max_grad_norm``, ``inherit_optimizer``, ``num_threads`` and ``obs_encoding``."""
    check_hidden(config.hidden)
    check_positive("max_grad_norm", config.max_grad_norm)
    check_bool("inherit_optimizer", config.inherit_optimizer)
    check_int("num_threads", config.num_threads, 1)
    check_choice("obs_encoding", config.obs_encoding, OBS_ENCODINGS)


def check_epsilon(config: Any, schedules: Sequence[str]) -> None:
    """Validate the epsilon-greedy fields of a config (tabular Q, DQN): ``epsilon_schedule``
    one of ``schedules``, ``epsilon``, ``epsilon_start``, ``epsilon_end`` in [0, 1], and
    ``epsilon_decay_episodes`` >= 0."""
    check_choice("epsilon_schedule", config.epsilon_schedule, schedules)
    for name in ("epsilon", "epsilon_start", "epsilon_end"):
        check_unit(name, getattr(config, name))
    check_positive("epsilon_decay_episodes", config.epsilon_decay_episodes, allow_zero=True)


def discrete_actions(action_space: spaces.Space, learner: str) -> int:
    """Number of actions of a ``Discrete`` action space; TypeError for any other space."""
    if not isinstance(action_space, spaces.Discrete):
        raise TypeError(
            f"action_space must be gymnasium.spaces.Discrete for {learner}; got "
            f"{type(action_space).__name__} (continuous actions are not supported)"
        )
    if int(action_space.start) != 0:
        raise ValueError(
            f"action_space must start at 0 for {learner}; got start={int(action_space.start)}"
        )
    return int(action_space.n)
