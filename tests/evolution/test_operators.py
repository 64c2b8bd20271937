import random

import gymnasium as gym
import numpy as np
import pytest
from deap import gp

from evorl_deap.bt import compile_bt, make_pset
from evorl_deap.evolution.operators import mate, mutate
from evorl_deap.evolution.toolbox import EvoRLIndividual
from evorl_deap.learners import QLearner


@pytest.fixture(scope="module")
def pset():
    return make_pset(gym.make("CartPole-v1"))


def q_state(seed, n_bins=10_000):
    rng = np.random.default_rng(seed)
    return {"q": rng.normal(size=(n_bins, 2)), "visits": rng.integers(0, 3, (n_bins, 2)) * 1.0,
            "age": np.array(float(seed))}


def agent(text, pset, state):
    ind = EvoRLIndividual(gp.PrimitiveTree.from_string(text, pset))
    ind.learned = state
    return ind


def test_mate_averages_exactly_and_keeps_trees_valid(pset):
    random.seed(0)
    s1, s2 = q_state(1), q_state(2)
    a = agent("selector(sequence(gt(x2, 0.0), a1), a0)", pset, s1)
    b = agent("sequence(le(x3, 0.5), learn)", pset, s2)
    mate(a, b, learner=QLearner())
    for child in (a, b):
        np.testing.assert_array_equal(child.learned["q"], (s1["q"] + s2["q"]) / 2)
        assert float(child.learned["age"]) == 1.5
        compile_bt(child, pset)  # still a valid tree of this pset
    assert a.learned["q"] is not b.learned["q"]


def test_mate_with_a_fresh_parent_copies_the_trained_one(pset):
    s1 = q_state(1)
    a = agent("a0", pset, s1)
    b = agent("learn", pset, None)
    mate(a, b, learner=QLearner())
    np.testing.assert_array_equal(b.learned["q"], s1["q"])


def test_mutate_respects_learned_mutpb(pset):
    random.seed(1)
    changed = 0
    for _ in range(200):
        state = q_state(3, n_bins=50)
        ind = agent("sequence(gt(x0, 0.1), learn)", pset, state)
        mutate(ind, pset, learner=QLearner(), learned_mutpb=0.25, learned_indpb=0.5)
        changed += not np.array_equal(ind.learned["q"], state["q"])
    assert 30 <= changed <= 72  # binomial(200, 0.25): mean 50


def test_mutate_learned_indpb_share(pset):
    random.seed(2)
    state = q_state(4, n_bins=5000)
    ind = agent("learn", pset, state)
    mutate(ind, pset, learner=QLearner(), learned_mutpb=1.0, learned_indpb=0.1)
    share = np.mean(ind.learned["q"] != state["q"])
    assert 0.09 < share < 0.11
    np.testing.assert_array_equal(ind.learned["visits"], state["visits"])


def test_mutate_is_deterministic_under_random_seed(pset):
    out = []
    for _ in range(2):
        random.seed(7)
        ind = agent("selector(sequence(gt(x2, 0.0), a1), a0)", pset, q_state(5, 100))
        for _ in range(5):
            mutate(ind, pset, learner=QLearner(), learned_mutpb=0.5)
        out.append((str(ind), ind.learned["q"].copy()))
    assert out[0][0] == out[1][0]
    np.testing.assert_array_equal(out[0][1], out[1][1])


def test_bad_probabilities(pset):
    ind = agent("learn", pset, q_state(1, 10))
    with pytest.raises(ValueError, match="learned_mutpb"):
        mutate(ind, pset, learner=QLearner(), learned_mutpb=2.0)
