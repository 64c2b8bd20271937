"""Environments with rewardless states, binning, and batched classic-control dynamics."""

from evorl_deap.envs.acrobot import AcrobotVectorEnv
from evorl_deap.envs.binning import (
    DEFAULT_BINS,
    DEFAULT_RANGES,
    Binning,
    default_ranges,
    make_binning,
)
from evorl_deap.envs.cartpole import CartPoleVectorEnv
from evorl_deap.envs.factory import PAPER_ENV_IDS, make_env, make_vec_env
from evorl_deap.envs.mountaincar import MountainCarVectorEnv
from evorl_deap.envs.plot import plot_rewardless_mask
from evorl_deap.envs.rewardless import (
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
    "DEFAULT_RANGES",
    "MountainCarVectorEnv",
    "PAPER_ENV_IDS",
    "RewardlessStates",
    "RewardlessVectorEnv",
    "default_ranges",
    "make_binning",
    "make_env",
    "make_mask",
    "make_vec_env",
    "plot_rewardless_mask",
    "rewardless_batch",
]
