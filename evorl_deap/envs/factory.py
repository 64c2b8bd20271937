"""``make_env`` and ``make_vec_env``: the paper's environments, always with the rewardless wrapper.

The wrapper is applied even at ``rewardless=0.0`` so ``info["rewardless"]`` and
``info["true_reward"]`` are always there. Two seeds play different parts: ``mask_seed``
chooses the rewardless bins (one per evolutionary run: the same problem for every individual)
and ``seed`` seeds the environment's first reset and its action space (one per evaluation).
``mask_seed`` defaults to ``seed``.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator, Sequence
from typing import Any

import gymnasium as gym

from evorl_deap.envs.acrobot import AcrobotVectorEnv
from evorl_deap.envs.mountaincar import MountainCarVectorEnv
from evorl_deap.envs.rewardless import RewardlessStates, RewardlessVectorEnv, check_fraction
from evorl_deap.envs.vector import _check_count

__all__ = ["PAPER_ENV_IDS", "make_env", "make_vec_env"]

#: The environments of the paper's experiments.
PAPER_ENV_IDS: tuple[str, ...] = ("CartPole-v0", "CartPole-v1", "Acrobot-v1", "MountainCar-v0")

# Ids with our numpy batched dynamics.
_BATCHED = {"Acrobot-v1": AcrobotVectorEnv, "MountainCar-v0": MountainCarVectorEnv}
# Ids whose registered vector entry point is gymnasium's numpy CartPoleVectorEnv.
_CARTPOLE = ("CartPole-v0", "CartPole-v1")


@contextlib.contextmanager
def _quiet_if_paper(env_id: str) -> Iterator[None]:
    """Silence gymnasium's "out of date" warning for the paper's CartPole-v0, which is used
    on purpose (its 200-step limit and 195 threshold are the paper's)."""
    with warnings.catch_warnings():
        if env_id in PAPER_ENV_IDS:
            warnings.filterwarnings("ignore", message=".*is out of date",
                                    category=DeprecationWarning)
        yield


def make_env(
    env_id: str,
    rewardless: float = 0.0,
    seed: int | None = None,
    *,
    bins: int | Sequence[int] | None = None,
    ranges: Sequence[tuple[float, float] | None] | None = None,
    mask_seed: Any = None,
    **gym_kwargs: Any,
) -> RewardlessStates:
    """``gym.make(env_id, **gym_kwargs)`` wrapped in :class:`RewardlessStates`.

    :param env_id: a registered gymnasium id, e.g. ``"CartPole-v0"``.
    :param rewardless: share of rewardless bins, in [0, 1].
    :param seed: seeds the first ``reset()`` (if called without a seed) and the action space.
    :param bins: bins per dimension (default by id).
    :param ranges: clipping ranges per dimension (default by id).
    :param mask_seed: chooses the rewardless bins; default ``seed``.
    :param gym_kwargs: passed to ``gym.make``.
    """
    check_fraction(rewardless, "rewardless")
    with _quiet_if_paper(env_id):
        env = gym.make(env_id, **gym_kwargs)
    wrapped = RewardlessStates(
        env, rewardless, bins=bins, ranges=ranges,
        seed=seed if mask_seed is None else mask_seed, reset_seed=seed,
    )
    if seed is not None:
        wrapped.action_space.seed(seed)
    return wrapped


def make_vec_env(
    env_id: str,
    num_envs: int,
    rewardless: float = 0.0,
    seed: int | None = None,
    *,
    bins: int | Sequence[int] | None = None,
    ranges: Sequence[tuple[float, float] | None] | None = None,
    mask_seed: Any = None,
) -> RewardlessVectorEnv:
    """``num_envs`` copies of ``env_id`` as one ``VectorEnv``, wrapped in
    :class:`RewardlessVectorEnv`.

    Backends: CartPole ids use gymnasium's numpy ``CartPoleVectorEnv`` (the registered 200 or
    500 step limit and reward threshold are kept); ``Acrobot-v1`` and ``MountainCar-v0`` use
    our :class:`~evorl_deap.envs.acrobot.AcrobotVectorEnv` and
    :class:`~evorl_deap.envs.mountaincar.MountainCarVectorEnv`; any other id uses
    ``SyncVectorEnv``. All truncate at the registered ``max_episode_steps`` and all autoreset
    in gymnasium's ``NEXT_STEP`` mode: the step after an episode ends returns the reset
    observation with reward 0 and ``terminated = truncated = False``, so code that sums
    returns must stop a row at its episode end (``alive &= ~(terminated | truncated)``).

    :param env_id: a registered gymnasium id.
    :param num_envs: number of parallel environments (>= 1).
    :param rewardless: share of rewardless bins, in [0, 1].
    :param seed: seeds the first ``reset()`` (if called without a seed) and the action space;
        with our batched envs and ``SyncVectorEnv`` row ``i`` gets ``seed + i``.
    :param bins: bins per dimension (default by id).
    :param ranges: clipping ranges per dimension (default by id).
    :param mask_seed: chooses the rewardless bins; default ``seed``.
    """
    num_envs = _check_count("num_envs", num_envs)
    check_fraction(rewardless, "rewardless")
    spec = gym.spec(env_id)
    if env_id in _BATCHED:
        env = _BATCHED[env_id](num_envs, max_episode_steps=spec.max_episode_steps, **spec.kwargs)
        env.spec = spec
    elif env_id in _CARTPOLE:
        with _quiet_if_paper(env_id):
            env = gym.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point")
    else:
        env = gym.make_vec(env_id, num_envs, vectorization_mode="sync")
    wrapped = RewardlessVectorEnv(
        env, rewardless, bins=bins, ranges=ranges,
        seed=seed if mask_seed is None else mask_seed, env_id=env_id, reset_seed=seed,
    )
    if seed is not None:
        wrapped.action_space.seed(seed)
    return wrapped
