import random

import gymnasium as gym
import numpy as np
import pytest
from deap import gp
from hypothesis import given, settings
from hypothesis import strategies as st

from evorl_deap.bt import compile_bt, make_pset
from evorl_deap.evolution.operators import mate, mut_learned, mutate
from evorl_deap.evolution.toolbox import EvoRLIndividual
from evorl_deap.learners import DQNLearner, QLearner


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


def test_mutate_changes_only_the_tree_by_default(pset):
    random.seed(3)
    for _ in range(50):
        state = q_state(6, n_bins=50)
        ind = agent("selector(sequence(gt(x2, 0.0), a1), a0)", pset, state)
        mutate(ind, pset, learner=QLearner())
        assert ind.learned is state


def test_bad_probabilities(pset):
    ind = agent("learn", pset, q_state(1, 10))
    with pytest.raises(ValueError, match="learned_mutpb"):
        mutate(ind, pset, learner=QLearner(), learned_mutpb=2.0)
    for bad in (-0.1, 1.5, "0.1", True):
        with pytest.raises(ValueError, match=r"indpb must be a number in \[0, 1\]; got"):
            mut_learned(ind, QLearner(), indpb=bad)


def test_mut_learned_always_perturbs_and_leaves_the_tree(pset):
    random.seed(4)
    text = "selector(sequence(gt(x2, 0.0), a1), a0)"
    state = q_state(7, n_bins=5000)
    ind = agent(text, pset, state)
    out = mut_learned(ind, QLearner(), indpb=0.1)
    assert out == (ind,) and out[0] is ind
    assert str(ind) == text
    share = np.mean(ind.learned["q"] != state["q"])
    assert 0.09 < share < 0.11
    np.testing.assert_array_equal(ind.learned["visits"], state["visits"])
    assert float(ind.learned["age"]) == float(state["age"])


def test_mut_learned_without_a_state_is_a_no_op(pset):
    ind = agent("a0", pset, None)
    random.seed(0)
    before = random.getstate()
    assert mut_learned(ind, QLearner()) == (ind,)
    assert ind.learned is None and random.getstate() == before
    assert mut_learned(ind, None) == (ind,)  # EA-only: no state, no learner needed


def test_mut_learned_needs_a_learner_for_a_state(pset):
    ind = agent("learn", pset, q_state(1, 10))
    with pytest.raises(ValueError, match="learner=None"):
        mut_learned(ind, None)


def test_mut_learned_perturbs_network_weights(pset):
    env = gym.make("CartPole-v1")
    config = DQNLearner(hidden=(8,))
    state = config.build(env.observation_space, env.action_space, seed=0).get_state()
    ind = agent("learn", pset, state)
    random.seed(5)
    mut_learned(ind, config, indpb=1.0)
    for key, value in state.items():
        if key.startswith("q_net."):  # the network's weights: every element perturbed
            assert np.all(ind.learned[key] != value), key
        else:  # age, optimizer moments, replay rows: inherited as they are
            np.testing.assert_array_equal(ind.learned[key], value, err_msg=key)


def test_mut_learned_is_deterministic_under_random_seed(pset):
    out = []
    for _ in range(2):
        random.seed(9)
        ind = agent("learn", pset, q_state(8, 200))
        for _ in range(3):
            mut_learned(ind, QLearner(), indpb=0.3)
        out.append(ind.learned["q"].copy())
    np.testing.assert_array_equal(out[0], out[1])


@settings(max_examples=40, deadline=None)
@given(indpb=st.floats(0.0, 1.0), seed=st.integers(0, 2**32 - 1))
def test_mut_learned_changes_only_q_values_with_its_share(pset, indpb, seed):
    random.seed(seed)
    state = q_state(seed % 1000, n_bins=2000)
    ind = agent("learn", pset, state)
    mut_learned(ind, QLearner(), indpb=indpb)
    changed = ind.learned["q"] != state["q"]
    n = changed.size
    # binomial(n, indpb): within 6 standard deviations (plus one element of slack)
    assert abs(changed.sum() - n * indpb) <= 6 * np.sqrt(n * indpb * (1 - indpb)) + 1
    assert ind.learned["q"].shape == state["q"].shape
    np.testing.assert_array_equal(ind.learned["visits"], state["visits"])
