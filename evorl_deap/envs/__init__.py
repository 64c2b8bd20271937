"""Environments with rewardless states, binning, and batched classic-control dynamics."""

from evorl_deap.envs.binning import (
    DEFAULT_BINS,
    DEFAULT_RANGES,
    Binning,
    default_ranges,
    make_binning,
)

__all__ = ["Binning", "DEFAULT_BINS", "DEFAULT_RANGES", "default_ranges", "make_binning"]
