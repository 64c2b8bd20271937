"""The learner protocol and the helpers every learner shares.

A learner is built from a small frozen config (``QLearner()``, ``DQNLearner()``,
``PPOLearner()``) and an environment's spaces. It sees the world as a semi-MDP: one
transition runs from a state where it acted to the next state where it acts again (the
instinct's steps in between are part of the environment), so ``observe`` takes the discounted
sum of the rewards in between and the discount ``gamma**k`` for the ``k`` env steps spanned.
The learned behaviour is a flat ``dict`` of numpy arrays (plus a 0-d ``"age"``), which is
what the mate averages and the mutation perturbs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from gymnasium import spaces

__all__ = [
    "Learner",
    "LearnerConfig",
    "RewardlessMode",
    "average_arrays",
    "check_state",
    "merge_replays",
    "perturb_arrays",
    "resolve_obs_encoding",
]

#: ``"skip"``: a transition that crossed a rewardless state is not used for an update (no
#: feedback); ``"zero"``: it is used with the reward the environment gave (0.0 there).
RewardlessMode = str
REWARDLESS_MODES = ("skip", "zero")
SCHEDULES = ("constant", "age")
#: ``obs_encoding`` values of the network learners: ``"auto"`` picks ``"one_hot"`` for a
#: ``Discrete`` observation space and ``"none"`` (flatten) for a ``Box``.
OBS_ENCODINGS = ("auto", "none", "one_hot")


def resolve_obs_encoding(observation_space: spaces.Space, encoding: str, learner: str) -> str:
    """The encoding a network learner uses for ``observation_space``: ``"none"`` (a ``Box``,
    flattened) or ``"one_hot"`` (a ``Discrete`` space, one input per state).

    :param encoding: ``"auto"`` (choose by the space), ``"none"`` or ``"one_hot"``.
    :param learner: the learner's name, for error messages.
    :raises ValueError: for an unknown encoding or one that does not fit the space.
    :raises TypeError: for a space that is neither ``Box`` nor ``Discrete``.
    """
    check_choice("obs_encoding", encoding, OBS_ENCODINGS)
    if isinstance(observation_space, spaces.Discrete):
        if encoding == "none":
            raise ValueError(
                f"observation_space is {observation_space}: {learner} needs vector "
                f"observations; pass obs_encoding='one_hot' (or 'auto') to encode the states"
            )
        return "one_hot"
    if isinstance(observation_space, spaces.Box):
        if encoding == "one_hot":
            raise ValueError(
                f"obs_encoding='one_hot' applies to Discrete observation spaces; use 'none' "
                f"or 'auto' for {type(observation_space).__name__}"
            )
        return "none"
    raise TypeError(
        f"observation_space must be a Box or Discrete space for {learner}; got "
        f"{type(observation_space).__name__}"
    )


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

    def observe(
        self,
        obs: Any,
        action: int,
        reward: float,
        next_obs: Any,
        discount: float,
        terminated: bool,
        feedback: bool = True,
    ) -> None:
        """One semi-MDP transition (see the module docstring); ``feedback=False`` if any of
        its env steps landed in a rewardless state."""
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
    derive from it and set their own defaults), validated once by :func:`check_common`."""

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
        check_common(self)


def check_common(config: Any) -> None:
    """Validate the fields every learner config has (and ``num_threads`` and
    ``obs_encoding``, which the network learners have)."""
    check_unit("gamma", config.gamma)
    check_positive("learning_rate", config.learning_rate)
    check_choice("rewardless", config.rewardless, REWARDLESS_MODES)
    if hasattr(config, "num_threads"):
        if not isinstance(config.num_threads, int) or config.num_threads < 1:
            raise ValueError(f"num_threads must be an int >= 1; got {config.num_threads!r}")
    check_positive("perturb_sigma", config.perturb_sigma, allow_zero=True)
    if hasattr(config, "obs_encoding"):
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


def check_state(
    state: Mapping[str, np.ndarray], expected: Mapping[str, tuple[int, ...]]
) -> dict[str, np.ndarray]:
    """Check that ``state`` has exactly the keys and shapes of ``expected``.

    :returns: a dict of float arrays (copies) in ``expected``'s key order.
    :raises ValueError: naming the missing/unexpected keys, or the key and both shapes.
    """
    if not isinstance(state, Mapping):
        raise TypeError(f"state must be a mapping of arrays; got {type(state).__name__}")
    missing = [k for k in expected if k not in state]
    extra = [k for k in state if k not in expected]
    if missing or extra:
        raise ValueError(f"state keys do not match: missing {missing}, unexpected {extra}")
    out = {}
    for key, shape in expected.items():
        arr = np.asarray(state[key])
        if arr.shape != tuple(shape):
            raise ValueError(
                f"state[{key!r}] has shape {arr.shape}; this learner expects {tuple(shape)}"
            )
        out[key] = np.array(arr, dtype=np.float64 if key in ("age", "q", "visits") else None)
    return out


def average_arrays(states: Sequence[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Element-wise mean of every array over ``states`` (the paper's mate).

    :raises ValueError: for an empty sequence or states with different keys/shapes.
    """
    if isinstance(states, Mapping) or len(states) == 0:
        raise ValueError("states must be a non-empty sequence of state dicts")
    first = states[0]
    for i, s in enumerate(states[1:], start=1):
        if set(s) != set(first):
            raise ValueError(
                f"states[{i}] has keys {sorted(s)}; states[0] has {sorted(first)}"
            )
        for k in first:
            if np.shape(s[k]) != np.shape(first[k]):
                raise ValueError(
                    f"states[{i}][{k!r}] has shape {np.shape(s[k])}; states[0] has "
                    f"{np.shape(first[k])}"
                )
    out = {}
    for k in first:
        ref = np.asarray(first[k])
        dtype = ref.dtype if np.issubdtype(ref.dtype, np.floating) else np.float64
        out[k] = np.mean([np.asarray(s[k], dtype=np.float64) for s in states], axis=0).astype(
            dtype
        )
    return out


def split_optional(
    state: Mapping[str, np.ndarray],
    expected: Mapping[str, tuple[int, ...]],
    optional: Mapping[str, Mapping[str, tuple[int, ...]]],
    skip: Sequence[str] = (),
) -> dict[str, np.ndarray]:
    """:func:`check_state` for a state whose ``optional`` groups of keys (``{group: {key:
    shape}}``) may each be wholly absent; keys in ``skip`` are allowed and left out (the
    caller checks them).

    :raises ValueError: naming missing or unexpected keys, a partly present group, or a shape.
    """
    if not isinstance(state, Mapping):
        raise TypeError(f"state must be a mapping of arrays; got {type(state).__name__}")
    want = dict(expected)
    for group, keys in optional.items():
        present = [k for k in keys if k in state]
        if present and len(present) != len(keys):
            missing = [k for k in keys if k not in state]
            raise ValueError(f"state keys do not match: the {group} arrays are partly present, "
                             f"missing {missing}")
        if present:
            want.update(keys)
    allowed = set(want) | {k for keys in optional.values() for k in keys} | set(skip)
    extra = [k for k in state if k not in allowed]
    if extra:
        missing = [k for k in expected if k not in state]
        raise ValueError(f"state keys do not match: missing {missing}, unexpected {extra}")
    return check_state({k: state[k] for k in want if k in state}, want)


def merge_replays(states: Sequence[Mapping[str, np.ndarray]], bound: int
                  ) -> dict[str, np.ndarray]:
    """The parents' ``replay.*`` arrays (one row per transition, oldest first) merged: their
    newest transitions taken in turn (the newest of ``states[0]``, the newest of ``states[1]``,
    the next newest of ``states[0]``, ...) up to ``bound``, in chronological order.

    :raises ValueError: if the states' replay keys differ.
    """
    keys = sorted(k for k in states[0] if k.startswith("replay."))
    for i, s in enumerate(states):
        if sorted(k for k in s if k.startswith("replay.")) != keys:
            raise ValueError(f"states[{i}] has other replay keys than states[0] ({keys})")
    if not keys:
        return {}
    sizes = [len(s[keys[0]]) for s in states]
    rank = np.concatenate([np.arange(n)[::-1] for n in sizes])  # 0: a parent's newest
    parent = np.concatenate([np.full(n, j) for j, n in enumerate(sizes)])
    order = np.lexsort((parent, rank))[:max(int(bound), 0)]
    order = order[np.lexsort((parent[order], -rank[order]))]
    return {k: np.concatenate([np.asarray(s[k]) for s in states])[order] for k in keys}


class NetStateMerging:
    """``average`` and ``perturb`` of the network learners' configs, whose states are weight
    arrays (keys starting with one of ``WEIGHT_PREFIXES``), the lineage ``"age"`` and what
    else the config inherits (optimizer moments, a target network, ``replay.*`` rows). Mixed
    into ``DQNLearner`` and ``PPOLearner``, which provide ``perturb_sigma`` and
    ``inherited_replay``."""

    WEIGHT_PREFIXES: tuple[str, ...] = ()

    def average(self, states: Sequence[Mapping[str, np.ndarray]], merge: str = "mean") -> dict:
        """Element-wise mean of every array (weights, age, moments: the paper's mate), except
        the replay rows, which :func:`merge_replays` merges up to ``inherited_replay``."""
        check_choice("merge", merge, ("mean",))
        if isinstance(states, Mapping) or len(states) == 0:
            raise ValueError("states must be a non-empty sequence of state dicts")
        rows = merge_replays(states, self.inherited_replay)
        out = average_arrays([{k: v for k, v in s.items() if not k.startswith("replay.")}
                              for s in states])
        out.update(rows)
        return out

    def perturb(
        self,
        state: Mapping[str, np.ndarray],
        rng: np.random.Generator,
        indpb: float,
        sigma: float | None = None,
    ) -> dict:
        """A new state with N(0, sigma) noise on each weight of the acting networks w.p.
        ``indpb``; everything else (age, moments, target network, replay) unchanged."""
        keys = [k for k in state if k.startswith(self.WEIGHT_PREFIXES)]
        return perturb_arrays(
            state, keys, rng, indpb, self.perturb_sigma if sigma is None else sigma
        )


def perturb_arrays(
    state: Mapping[str, np.ndarray],
    keys: Sequence[str],
    rng: np.random.Generator,
    indpb: float,
    sigma: float,
) -> dict[str, np.ndarray]:
    """A new state with N(0, ``sigma``) noise on each element of ``keys`` w.p. ``indpb``.

    Arrays not in ``keys`` (visits, age) are copied unchanged.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator; got {type(rng).__name__}")
    check_unit("indpb", indpb)
    check_positive("sigma", sigma, allow_zero=True)
    out = {k: np.array(v, copy=True) for k, v in state.items()}
    for k in keys:
        if k not in out:
            raise ValueError(f"state has no key {k!r}; keys are {sorted(out)}")
        arr = out[k]
        mask = rng.random(arr.shape) < indpb
        noise = rng.normal(0.0, sigma, size=arr.shape)
        out[k] = np.where(mask, arr + noise, arr).astype(arr.dtype)
    return out
