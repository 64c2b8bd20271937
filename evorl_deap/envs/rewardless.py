"""Environments with rewardless states (the paper's Section 5 testbed).

The observation space is cut into uniform bins (:mod:`evorl_deap.envs.binning`) and an exact,
seeded share of the bins is marked rewardless. A step whose *new* observation lies in a marked
bin returns reward 0.0 and ``info["rewardless"] = True``; observations, dynamics,
terminations and truncations are untouched, and the true reward is always in
``info["true_reward"]`` so fitness can be measured on it.

:class:`RewardlessStates` wraps one ``gymnasium.Env``; :class:`RewardlessVectorEnv` wraps a
``gymnasium.vector.VectorEnv`` with the same mask semantics row by row.

Some environments legitimately leave their declared observation bounds (LunarLander's
height and angle). Binning clips such an observation into the outermost bin of each dimension; the
wrappers say so once per environment with an :class:`ObservationBoundsWarning` and never
change the observation itself, so learners and fitness see the true values.
"""

from __future__ import annotations

import numbers
import warnings
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import VectorEnv, VectorWrapper

from evorl_deap.envs.binning import Binning, make_binning

__all__ = [
    "ObservationBoundsWarning",
    "RewardlessStates",
    "RewardlessVectorEnv",
    "check_fraction",
    "make_mask",
    "rewardless_batch",
]


class ObservationBoundsWarning(UserWarning):
    """An environment returned an observation outside its observation space's bounds; it is
    clipped into the outermost bins for binning only."""


# The paper's environments keep their observations inside their declared bounds (gymnasium
# clips Acrobot's and MountainCar's velocities; CartPole terminates well inside its position
# and angle bounds), so their steps skip the bounds test.
_IN_BOUNDS_IDS = ("CartPole-v0", "CartPole-v1", "Acrobot-v1", "MountainCar-v0")


class _BoundsWatch:
    """Tests observations against a Box space's finite bounds until the first one outside
    them, then warns once and stops testing."""

    def __init__(self, space: spaces.Space, env_id: str | None):
        self.active = False
        self.env_id = env_id
        if isinstance(space, spaces.Box) and env_id not in _IN_BOUNDS_IDS:
            low = np.asarray(space.low, dtype=np.float64).reshape(-1)
            high = np.asarray(space.high, dtype=np.float64).reshape(-1)
            finite = np.isfinite(low) | np.isfinite(high)
            if finite.any():
                self.active = True
                self.low = np.where(np.isfinite(low), low, -np.inf)
                self.high = np.where(np.isfinite(high), high, np.inf)

    def check(self, obs, batch: bool = False) -> None:
        arr = np.asarray(obs, dtype=np.float64)
        arr = arr.reshape(len(arr), -1) if batch else arr.reshape(-1)
        outside = (arr < self.low) | (arr > self.high)
        if outside.any():
            self.active = False
            # One text per env id, so Python's warning filter shows it once per process.
            warnings.warn(
                f"{self.env_id or 'the environment'} returned an observation outside its "
                f"observation space's bounds; for binning (the rewardless "
                f"mask, Q-table cells) it is clipped into the outermost bins, while learners "
                f"and fitness see the true value. Pass ranges= to bin a wider range.",
                ObservationBoundsWarning, stacklevel=1,
            )


def check_fraction(fraction: Any, name: str = "fraction") -> float:
    """``fraction`` as a float, or a ``ValueError``/``TypeError`` unless it is in [0, 1]."""
    if isinstance(fraction, bool) or not isinstance(fraction, numbers.Real):
        raise TypeError(f"{name} must be a number in [0, 1]; got {fraction!r}")
    value = float(fraction)
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be in [0, 1]; got {fraction!r}")
    return value


def make_mask(n_bins: int, fraction: float, seed: Any = None) -> np.ndarray:
    """A flat bool mask with exactly ``round(fraction * n_bins)`` ``True`` entries.

    :param n_bins: number of bins (>= 1).
    :param fraction: share of rewardless bins, in [0, 1].
    :param seed: anything ``np.random.default_rng`` accepts; same seed, same mask.
    """
    fraction = check_fraction(fraction)
    if isinstance(n_bins, bool) or not isinstance(n_bins, (int, np.integer)) or n_bins < 1:
        raise ValueError(f"n_bins must be an integer >= 1; got {n_bins!r}")
    k = round(fraction * int(n_bins))
    mask = np.zeros(int(n_bins), dtype=np.bool_)
    mask[np.random.default_rng(seed).choice(int(n_bins), size=k, replace=False)] = True
    return mask


def rewardless_batch(binning: Binning, mask: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """``mask`` looked up at the bins of a batch of observations, shape ``(n,)``.

    :param binning: the binning the mask is defined on.
    :param mask: flat bool mask of length ``binning.n_bins``.
    :param obs: observations, shape ``(n, d)`` (``(n,)`` for a ``Discrete`` space).
    """
    return mask[binning.index_batch(obs)]


#: Largest rewardless mask (bins) the wrappers build: choosing a share of 10^8 bins would take
#: gigabytes. A finer grid than this needs fewer ``bins=`` per dimension.
MAX_MASK_BINS = 10_000_000


def _binning_for(
    observation_space: spaces.Space,
    bins: int | Sequence[int] | None,
    ranges: Sequence[tuple[float, float] | None] | None,
    env_id: str | None,
) -> Binning:
    if isinstance(observation_space, (spaces.Dict, spaces.Tuple)):
        raise ValueError(
            f"observation_space must be a Box or Discrete space to be binned; got "
            f"{type(observation_space).__name__}"
        )
    binning = make_binning(observation_space, bins=bins, ranges=ranges, env_id=env_id)
    if binning.n_bins > MAX_MASK_BINS:
        raise ValueError(
            f"bins={bins!r} makes {binning.n_bins:,} bins over {binning.ndim} dimensions; the "
            f"rewardless mask allows at most {MAX_MASK_BINS:,}: pass fewer bins= per dimension"
        )
    return binning


class _MaskMixin:
    """``binning``, ``mask``, ``fraction`` and ``is_rewardless`` shared by both wrappers."""

    binning: Binning
    mask: np.ndarray
    fraction: float
    _single_space: spaces.Space

    @property
    def n_rewardless(self) -> int:
        """Number of rewardless bins."""
        return int(self.mask.sum())

    def is_rewardless(self, obs) -> bool | np.ndarray:
        """Whether observations lie in rewardless bins.

        :param obs: one observation (returns a ``bool``) or a batch with one more leading
            dimension, ``(n, *obs_shape)`` (returns a bool array of shape ``(n,)``).
        """
        arr = np.asarray(obs)
        one_ndim = len(self._single_space.shape or ())
        if self.binning.discrete:
            one_ndim = 0
        if arr.ndim == one_ndim:
            flat = arr if self.binning.discrete else arr.reshape(-1)
            return bool(self.mask[self.binning.index(flat)])
        if arr.ndim == one_ndim + 1:
            flat = arr if self.binning.discrete else arr.reshape(arr.shape[0], -1)
            return self.mask[self.binning.index_batch(flat)]
        raise ValueError(
            f"obs must be one observation of shape {self._single_space.shape} or a batch of "
            f"them; got shape {arr.shape}"
        )


class RewardlessStates(_MaskMixin, gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Withhold the reward in a seeded, exact share of the observation space's bins.

    ``step`` returns reward 0.0 and ``info["rewardless"] = True`` when the new observation's
    bin is rewardless, else the true reward and ``False``; ``info["true_reward"]`` always
    holds the true reward, and ``info["bin"]`` the observation's flat bin index (so a tabular
    learner on the same binning need not recompute it). ``reset``'s info has ``"rewardless"``
    and ``"bin"`` for the initial observation.

    :param env: the environment; its observation space must be a ``Box`` or ``Discrete``.
    :param fraction: share of rewardless bins, in [0, 1]; exactly
        ``round(fraction * n_bins)`` bins are marked.
    :param bins: bins per dimension, an int or one per dimension (default by ``env.spec.id``,
        see :data:`~evorl_deap.envs.binning.DEFAULT_BINS`).
    :param ranges: ``(low, high)`` per dimension for clipping (default by ``env.spec.id``,
        else the space's bounds, see :func:`~evorl_deap.envs.binning.make_binning`).
    :param seed: chooses the mask (``np.random.default_rng(seed)``).
    :param reset_seed: if given, the first ``reset()`` called without a seed uses it (this is
        how :func:`~evorl_deap.envs.make_env` seeds the environment).

    The constructor arguments are recorded (``gymnasium.utils.RecordConstructorArgs``), so
    ``env.spec`` lists this wrapper and ``gym.make(env.spec)`` rebuilds the same rewardless
    environment, with the same mask.
    """

    def __init__(
        self,
        env: gym.Env,
        fraction: float,
        bins: int | Sequence[int] | None = None,
        ranges: Sequence[tuple[float, float] | None] | None = None,
        seed: Any = None,
        *,
        reset_seed: int | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, fraction=fraction, bins=bins, ranges=ranges, seed=seed, reset_seed=reset_seed
        )
        gym.Wrapper.__init__(self, env)
        self.fraction = check_fraction(fraction)
        env_id = env.spec.id if env.spec is not None else None
        self._single_space = env.observation_space
        self.binning = _binning_for(env.observation_space, bins, ranges, env_id)
        self.mask = make_mask(self.binning.n_bins, self.fraction, seed)
        self._reset_seed = reset_seed
        self._bounds = _BoundsWatch(env.observation_space, env_id)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        # The stored seed belongs to the first reset only, whether or not that reset got a
        # seed of its own; later resets continue the env's stream.
        if seed is None:
            seed = self._reset_seed
        self._reset_seed = None
        obs, info = self.env.reset(seed=seed, options=options)
        if self._bounds.active:
            self._bounds.check(obs)
        cell = self.binning.index(obs)
        info["bin"] = cell
        info["rewardless"] = bool(self.mask[cell])
        return obs, info

    def step(self, action) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self._bounds.active:
            self._bounds.check(obs)
        cell = self.binning.index(obs)
        rewardless = bool(self.mask[cell])
        info["bin"] = cell
        info["true_reward"] = reward
        info["rewardless"] = rewardless
        return obs, (0.0 if rewardless else reward), terminated, truncated, info


class RewardlessVectorEnv(_MaskMixin, VectorWrapper):
    """:class:`RewardlessStates` for a ``VectorEnv``: the same mask for every row.

    ``info["rewardless"]`` (bool), ``info["true_reward"]`` and ``info["bin"]`` (flat bin
    indices) are ``(num_envs,)`` arrays; the reward is 0.0 in rewardless rows. Autoreset
    steps (reward 0 from the env) are masked like any other step, from the reset
    observation; they carry no reward either way.

    :param env: a vector env with a ``Box`` or ``Discrete`` single observation space.
    :param fraction: share of rewardless bins, in [0, 1].
    :param bins: as for :class:`RewardlessStates`.
    :param ranges: as for :class:`RewardlessStates`.
    :param seed: chooses the mask; the same seed gives the same mask as
        :class:`RewardlessStates` on the same space.
    :param env_id: id used for default bins and ranges (default: ``env.spec.id``).
    :param reset_seed: if given, the first ``reset()`` called without a seed uses it.
    """

    def __init__(
        self,
        env: VectorEnv,
        fraction: float,
        bins: int | Sequence[int] | None = None,
        ranges: Sequence[tuple[float, float] | None] | None = None,
        seed: Any = None,
        *,
        env_id: str | None = None,
        reset_seed: int | list[int] | None = None,
    ) -> None:
        super().__init__(env)
        self.fraction = check_fraction(fraction)
        if env_id is None and env.spec is not None:
            env_id = env.spec.id
        self._single_space = env.single_observation_space
        self.binning = _binning_for(env.single_observation_space, bins, ranges, env_id)
        self.mask = make_mask(self.binning.n_bins, self.fraction, seed)
        self._reset_seed = reset_seed
        self._bounds = _BoundsWatch(env.single_observation_space, env_id)

    def reset(
        self,
        *,
        seed: int | list[int] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[Any, dict[str, Any]]:
        # The stored seed belongs to the first reset only, whether or not that reset got a
        # seed of its own; later resets continue the env's stream.
        if seed is None:
            seed = self._reset_seed
        self._reset_seed = None
        obs, info = self.env.reset(seed=seed, options=options)
        if self._bounds.active:
            self._bounds.check(obs, batch=True)
        cells = self.binning.index_batch(self._flat(obs))
        info["bin"] = cells
        info["rewardless"] = self.mask[cells]
        return obs, info

    def _flat(self, obs: np.ndarray) -> np.ndarray:
        return obs if obs.ndim <= 2 else obs.reshape(obs.shape[0], -1)

    def step(self, actions) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(actions)
        if self._bounds.active:
            self._bounds.check(obs, batch=True)
        cells = self.binning.index_batch(self._flat(obs))
        rewardless = self.mask[cells]
        info["bin"] = cells
        info["true_reward"] = reward
        info["rewardless"] = rewardless
        masked = reward.copy()
        masked[rewardless] = 0.0
        return obs, masked, terminated, truncated, info
