"""Environments with rewardless states, binning, and batched classic-control dynamics."""

from evorl_deap.envs.acrobot import AcrobotVectorEnv
from evorl_deap.envs.binning import (
    DEFAULT_BINS,
    DEFAULT_RANGES,
    MAX_DEFAULT_CELLS,
    Binning,
    default_bins,
    default_ranges,
    make_binning,
)
from evorl_deap.envs.cartpole import CartPoleVectorEnv
from evorl_deap.envs.factory import (
    DEFAULT_MAX_EPISODE_STEPS,
    PAPER_ENV_IDS,
    env_spec,
    gym_kwargs_for,
    make_env,
    make_vec_env,
)
from evorl_deap.envs.mountaincar import MountainCarVectorEnv
from evorl_deap.envs.plot import plot_rewardless_mask
from evorl_deap.envs.rewardless import (
    ObservationBoundsWarning,
    RewardlessStates,
    RewardlessVectorEnv,
    make_mask,
    rewardless_batch,
)
from evorl_deap.envs.vector import BatchedVectorEnv

__all__ = [
    "AcrobotVectorEnv",
    "BatchedVectorEnv",
    "CartPoleVectorEnv",
    "Binning",
    "DEFAULT_BINS",
    "DEFAULT_MAX_EPISODE_STEPS",
    "DEFAULT_RANGES",
    "MAX_DEFAULT_CELLS",
    "MountainCarVectorEnv",
    "ObservationBoundsWarning",
    "PAPER_ENV_IDS",
    "RewardlessStates",
    "RewardlessVectorEnv",
    "default_bins",
    "default_ranges",
    "env_spec",
    "gym_kwargs_for",
    "make_binning",
    "make_env",
    "make_mask",
    "make_vec_env",
    "plot_rewardless_mask",
    "rewardless_batch",
]
