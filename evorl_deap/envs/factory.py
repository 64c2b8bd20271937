"""``make_env`` and ``make_vec_env``: gymnasium environments, always with the rewardless wrapper.

Any gymnasium id with a ``Discrete`` action space and a ``Box`` or ``Discrete`` observation
space works, including ``"module:Id-v0"`` (gymnasium imports ``module``, whose import registers
the id). An environment registered without a time limit (``max_episode_steps=None``, e.g.
CliffWalking-v1) is capped at :data:`DEFAULT_MAX_EPISODE_STEPS` steps so every episode ends;
pass ``max_episode_steps=`` to choose another cap. The wrapper is applied even at
``rewardless=0.0`` so ``info["rewardless"]`` and ``info["true_reward"]`` are always there.

Two seeds play different parts: ``mask_seed`` chooses the rewardless bins (one per
evolutionary run: the same problem for every individual) and ``seed`` seeds the environment's
first reset and its action space (one per evaluation). ``mask_seed`` defaults to ``seed``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import warnings
from collections.abc import Iterator, Sequence
from typing import Any

import gymnasium as gym

from evorl_deap.envs.acrobot import AcrobotPhysics, AcrobotVectorEnv
from evorl_deap.envs.cartpole import CartPolePhysics
from evorl_deap.envs.mountaincar import MountainCarPhysics, MountainCarVectorEnv
from evorl_deap.envs.rewardless import RewardlessStates, RewardlessVectorEnv, check_fraction
from evorl_deap.envs.rows import RowPhysics
from evorl_deap.envs.vector import _check_count

__all__ = [
    "BATCHED_ENV_IDS",
    "DEFAULT_MAX_EPISODE_STEPS",
    "PAPER_ENV_IDS",
    "env_spec",
    "gym_kwargs_for",
    "make_env",
    "make_vec_env",
    "row_physics",
]

#: The environments of the paper's experiments.
PAPER_ENV_IDS: tuple[str, ...] = ("CartPole-v0", "CartPole-v1", "Acrobot-v1", "MountainCar-v0")

#: Episode cap for environments registered without one (``max_episode_steps=None``): without
#: it an agent that never reaches a terminal state (CliffWalking's greedy walk into a wall)
#: would run forever. Registered limits are kept; ``max_episode_steps=`` overrides both.
DEFAULT_MAX_EPISODE_STEPS = 1000

# Ids with our numpy batched dynamics.
_BATCHED = {"Acrobot-v1": AcrobotVectorEnv, "MountainCar-v0": MountainCarVectorEnv}
_ROW_PHYSICS = {
    "CartPole-v0": CartPolePhysics,
    "CartPole-v1": CartPolePhysics,
    "Acrobot-v1": AcrobotPhysics,
    "MountainCar-v0": MountainCarPhysics,
}
#: Environment ids with a :class:`~evorl_deap.envs.rows.RowPhysics` (see :func:`row_physics`).
BATCHED_ENV_IDS: tuple[str, ...] = tuple(_ROW_PHYSICS)
# Ids whose registered vector entry point is gymnasium's numpy CartPoleVectorEnv.
_CARTPOLE = ("CartPole-v0", "CartPole-v1")


@contextlib.contextmanager
def _quiet_if_paper(env_id: str) -> Iterator[None]:
    """Silence gymnasium's "out of date" warning for the paper's CartPole-v0, which is used
    on purpose (its 200-step limit and 195 threshold are the paper's). Other ids leave the
    warning filters alone: changing them resets Python's record of warnings already shown,
    which would repeat the once-per-process bounds warning of every new environment."""
    if env_id not in PAPER_ENV_IDS:
        yield
        return
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*is out of date", category=DeprecationWarning)
        yield


def env_spec(env_id: str) -> gym.envs.registration.EnvSpec:
    """The registered spec of ``env_id``; ``"module:Id-v0"`` imports ``module`` first.

    :raises ValueError: naming the id when it is not a string or not registered.
    """
    if not isinstance(env_id, str) or not env_id:
        raise ValueError(f"env_id must be a gymnasium id string; got {env_id!r}")
    module, _, name = env_id.rpartition(":")
    if module:
        try:
            importlib.import_module(module)
        except ImportError as exc:
            raise ValueError(f"env id {env_id!r}: cannot import module {module!r} ({exc})") \
                from None
    try:
        with _quiet_if_paper(env_id):
            return gym.spec(name)
    except gym.error.Error as exc:
        raise ValueError(f"unknown env id {env_id!r} (not registered in gymnasium): "
                         f"{exc}") from None


def row_physics(env_id: str) -> RowPhysics:
    """The row physics of a registered id, with the registration's constructor arguments.

    :param env_id: one of :data:`BATCHED_ENV_IDS`.
    :raises ValueError: naming the id and the allowed ones.
    """
    if env_id not in _ROW_PHYSICS:
        raise ValueError(f"env_id must be one of {BATCHED_ENV_IDS} (ids with row physics); "
                         f"got {env_id!r}")
    return _ROW_PHYSICS[env_id](**env_spec(env_id).kwargs)


def gym_kwargs_for(env_id: str, gym_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """``gym_kwargs`` with the episode cap added where ``env_id`` registers none.

    :param env_id: a gymnasium id (``"module:Id-v0"`` imports ``module``).
    :param gym_kwargs: keyword arguments for ``gym.make`` (env constructor arguments and
        ``max_episode_steps``); ``None`` for none.
    :returns: a new dict; ``max_episode_steps`` is :data:`DEFAULT_MAX_EPISODE_STEPS` when
        neither ``gym_kwargs`` nor the registration sets one.
    """
    if gym_kwargs is not None and not isinstance(gym_kwargs, dict):
        raise TypeError(f"env_kwargs must be a dict of keyword arguments for gym.make; got "
                        f"{type(gym_kwargs).__name__}")
    out = dict(gym_kwargs or {})
    bad = [k for k in out if not isinstance(k, str) or not k.isidentifier()]
    if bad:
        raise ValueError(f"env_kwargs keys must be identifiers; got {bad}")
    if out.get("max_episode_steps") is None:
        out.pop("max_episode_steps", None)
        if env_spec(env_id).max_episode_steps is None:
            out["max_episode_steps"] = DEFAULT_MAX_EPISODE_STEPS
    else:
        steps = out["max_episode_steps"]
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
            raise ValueError(f"max_episode_steps must be an integer >= 1; got {steps!r}")
    return out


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
    :param gym_kwargs: passed to ``gym.make`` (e.g. ``is_slippery=False``,
        ``max_episode_steps=50``); an id registered without a time limit gets
        ``max_episode_steps=DEFAULT_MAX_EPISODE_STEPS`` (see :func:`gym_kwargs_for`).
    """
    check_fraction(rewardless, "rewardless")
    gym_kwargs = gym_kwargs_for(env_id, gym_kwargs)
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
    **gym_kwargs: Any,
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
    :param gym_kwargs: as for :func:`make_env`, for every copy.
    """
    num_envs = _check_count("num_envs", num_envs)
    check_fraction(rewardless, "rewardless")
    gym_kwargs = gym_kwargs_for(env_id, gym_kwargs)
    spec = env_spec(env_id)
    if env_id in _BATCHED:
        kwargs = {"max_episode_steps": spec.max_episode_steps, **spec.kwargs, **gym_kwargs}
        env = _BATCHED[env_id](num_envs, **kwargs)
        steps = kwargs["max_episode_steps"]
        env.spec = spec if not gym_kwargs else dataclasses.replace(
            spec, max_episode_steps=steps,
            kwargs={k: v for k, v in kwargs.items() if k != "max_episode_steps"})
    elif env_id in _CARTPOLE:
        with _quiet_if_paper(env_id):
            env = gym.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point",
                               **gym_kwargs)
    else:
        env = gym.make_vec(env_id, num_envs, vectorization_mode="sync", **gym_kwargs)
    wrapped = RewardlessVectorEnv(
        env, rewardless, bins=bins, ranges=ranges,
        seed=seed if mask_seed is None else mask_seed, env_id=env_id, reset_seed=seed,
    )
    if seed is not None:
        wrapped.action_space.seed(seed)
    return wrapped
