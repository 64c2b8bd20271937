"""make_pset: spaces, ranges, node choice, pickling and bad input (evorl_deap/bt/pset.py)."""

from __future__ import annotations

import dataclasses
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from evorl_deap.bt import ALL_NODES, DEFAULT_NODES, BTSpec, make_pset


def test_cartpole_defaults():
    pset = make_pset(gym.make("CartPole-v1"))
    spec = pset.bt_spec
    assert isinstance(spec, BTSpec)
    assert (spec.n_features, spec.n_actions, spec.default_action) == (4, 2, 0)
    assert spec.feature_names == ("x0", "x1", "x2", "x3")
    assert spec.ranges[1] == (-3.0, 3.0) and spec.ranges[3] == (-3.5, 3.5)  # documented
    assert spec.nodes == DEFAULT_NODES and "learn" in spec.nodes
    assert {"a0", "a1", "learn", "le", "gt", "x3"} <= set(pset.mapping)
    assert "parallel_all" not in pset.mapping


@pytest.mark.parametrize("env_id", ["Acrobot-v1", "MountainCar-v0"])
def test_bounded_envs(env_id):
    env = gym.make(env_id)
    spec = make_pset(env).bt_spec
    assert spec.n_features == env.observation_space.shape[0]
    assert spec.n_actions == env.action_space.n
    assert all(lo < hi for lo, hi in spec.ranges)


def test_spaces_pair_multidim_names_and_nodes():
    obs = spaces.Box(-1.0, 1.0, shape=(2, 3))
    pset = make_pset((obs, spaces.Discrete(4)), nodes=["gt", "sequence"],
                     feature_names=list("abcdef"), default_action=3)
    spec = pset.bt_spec
    assert spec.n_features == 6 and spec.obs_shape == (2, 3) and spec.default_action == 3
    assert spec.nodes == ("sequence", "gt")  # canonical order, no learn: EA-only
    assert "learn" not in pset.mapping and "f" in pset.mapping


def test_discrete_observation_space():
    spec = make_pset((spaces.Discrete(5, start=3), spaces.Discrete(2))).bt_spec
    assert spec.discrete_obs and spec.n_features == 1 and spec.ranges == ((3.0, 7.0),)


def test_user_ranges_override_and_fill_unbounded():
    obs = spaces.Box(np.array([-np.inf, 0.0]), np.array([np.inf, 1.0]), dtype=np.float64)
    spec = make_pset((obs, spaces.Discrete(2)), ranges=[(-5, 5), None]).bt_spec
    assert spec.ranges == ((-5.0, 5.0), (0.0, 1.0))


def test_pset_pickles(full_pset):
    clone = pickle.loads(pickle.dumps(full_pset))
    assert clone.bt_spec == full_pset.bt_spec
    assert sorted(clone.mapping) == sorted(full_pset.mapping)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"env_or_spaces": (spaces.Box(-1, 1, (2,)), spaces.Box(-1, 1, (1,)))}, TypeError,
         "action_space"),
        ({"env_or_spaces": (spaces.Box(-np.inf, np.inf, (2,)), spaces.Discrete(2))},
         ValueError, "ranges="),
        ({"env_or_spaces": (spaces.MultiBinary(3), spaces.Discrete(2))}, TypeError,
         "observation_space"),
        ({"env_or_spaces": (spaces.Box(-1, 1, (2,)), spaces.Discrete(2, start=1))},
         ValueError, "action_space"),
        ({"env_or_spaces": "CartPole-v1"}, TypeError, "env_or_spaces"),
        ({"nodes": ["sequence", "fork"]}, ValueError, "nodes"),
        ({"nodes": "sequence"}, TypeError, "nodes"),
        ({"ranges": [(0, 1)]}, ValueError, "ranges"),
        ({"ranges": [(1, 0), None]}, ValueError, r"ranges\[0\]"),
        ({"feature_names": ["a"]}, ValueError, "feature_names"),
        ({"feature_names": ["a", "a"]}, ValueError, "unique"),
        ({"feature_names": ["a b", "c"]}, ValueError, "identifiers"),
        ({"feature_names": ["le", "c"]}, ValueError, "node or action"),
        ({"default_action": 2}, ValueError, "default_action"),
        ({"default_action": 1.0}, TypeError, "default_action"),
    ],
)
def test_bad_input(kwargs, error, match):
    args = {"env_or_spaces": (spaces.Box(-1, 1, (2,)), spaces.Discrete(2))} | kwargs
    with pytest.raises(error, match=match):
        make_pset(args.pop("env_or_spaces"), **args)


def test_loop_limit_is_gone():
    """A loop bound changed no decision (stateless ticks), so there is none to set."""
    with pytest.raises(TypeError, match="loop_limit"):
        make_pset((spaces.Box(-1, 1, (2,)), spaces.Discrete(2)), loop_limit=3)
    assert "loop_limit" not in {f.name for f in dataclasses.fields(BTSpec)}


def test_all_nodes_register(full_pset):
    assert set(ALL_NODES) <= set(full_pset.mapping)
