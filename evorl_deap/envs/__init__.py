"""Environments with rewardless states, binning, batched classic-control dynamics, and rows
(:class:`RowPhysics`, :class:`GymRows`) that the evaluation's lockstep loops step."""

from evorl_deap.envs.acrobot import AcrobotPhysics, AcrobotVectorEnv
from evorl_deap.envs.binning import (
    DEFAULT_BINS,
    DEFAULT_RANGES,
    MAX_DEFAULT_CELLS,
    Binning,
    default_bins,
    default_ranges,
    make_binning,
)
from evorl_deap.envs.cartpole import CartPolePhysics, CartPoleVectorEnv
from evorl_deap.envs.factory import (
    BATCHED_ENV_IDS,
    DEFAULT_MAX_EPISODE_STEPS,
    PAPER_ENV_IDS,
    env_spec,
    gym_kwargs_for,
    make_env,
    make_vec_env,
    row_physics,
)
from evorl_deap.envs.gymnasium_rows import GymRows, env_rows, gym_rows
from evorl_deap.envs.mountaincar import MountainCarPhysics, MountainCarVectorEnv
from evorl_deap.envs.plot import plot_rewardless_mask
from evorl_deap.envs.rewardless import (
    ObservationBoundsWarning,
    RewardlessStates,
    RewardlessVectorEnv,
    make_mask,
    rewardless_batch,
)
from evorl_deap.envs.rows import RowPhysics
from evorl_deap.envs.vector import BatchedVectorEnv

__all__ = [
    "AcrobotPhysics",
    "AcrobotVectorEnv",
    "BATCHED_ENV_IDS",
    "BatchedVectorEnv",
    "CartPolePhysics",
    "CartPoleVectorEnv",
    "Binning",
    "DEFAULT_BINS",
    "DEFAULT_MAX_EPISODE_STEPS",
    "DEFAULT_RANGES",
    "GymRows",
    "MAX_DEFAULT_CELLS",
    "MountainCarPhysics",
    "MountainCarVectorEnv",
    "ObservationBoundsWarning",
    "PAPER_ENV_IDS",
    "RewardlessStates",
    "RewardlessVectorEnv",
    "RowPhysics",
    "default_bins",
    "default_ranges",
    "env_spec",
    "gym_kwargs_for",
    "env_rows",
    "gym_rows",
    "make_binning",
    "make_env",
    "make_mask",
    "make_vec_env",
    "plot_rewardless_mask",
    "rewardless_batch",
    "row_physics",
]
