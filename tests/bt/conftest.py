"""Shared fixtures and helpers for the behaviour-tree tests."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from deap import gp
from gymnasium import spaces

from evorl_deap.bt import ALL_NODES, make_pset


@pytest.fixture(scope="session")
def cart_pset():
    return make_pset(gym.make("CartPole-v1"))


@pytest.fixture(scope="session")
def full_pset():
    """Every node type, 3 features with different ranges, 3 actions."""
    obs = spaces.Box(np.array([-1.0, 0.0, -50.0]), np.array([1.0, 10.0, 50.0]),
                     dtype=np.float64)
    return make_pset((obs, spaces.Discrete(3)), nodes=ALL_NODES)


@pytest.fixture(scope="session")
def discrete_pset():
    return make_pset((spaces.Discrete(7, start=2), spaces.Discrete(2)), nodes=ALL_NODES)


def tree(text: str, pset) -> gp.PrimitiveTree:
    return gp.PrimitiveTree.from_string(text, pset)
