"""Tiny runs shared by the experiments tests (population 4, infancy 1, maturity 2)."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib import colors

from evorl_deap.experiments.runner import run_one
from evorl_deap.experiments.spec import RunConfig

TINY = {"population_size": 4, "infancy_episodes": 1, "eval_episodes": 2, "budget": 12}


def share_of_colour(pixels: np.ndarray, colour: str) -> float:
    """The share of an image's pixels within 0.02 of ``colour`` on every channel."""
    want = np.array(colors.to_rgb(colour))
    return float((np.abs(pixels[..., :3] - want).max(axis=-1) < 0.02).mean())


def tiny(**kwargs) -> RunConfig:
    """A run config of three tiny generations (12 training episodes)."""
    return RunConfig(**{**TINY, **kwargs})


@pytest.fixture(scope="session")
def two_cell_runs(tmp_path_factory):
    """eq and q on CartPole-v0 at 0% and 30%, plus ea, two seeds each."""
    root = tmp_path_factory.mktemp("runs")
    for method in ("eq", "q", "ea"):
        for share in (0.0, 0.3):
            if method == "ea" and share:
                continue
            for seed in (0, 1):
                config = tiny(method=method, rewardless=share, seed=seed)
                run_one(config, root / config.name, progress=False)
    return root
