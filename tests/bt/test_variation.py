"""cx_bt / mut_bt: validity, limits, in place, determinism (evorl_deap/bt/variation.py)."""

from __future__ import annotations

import pickle
import random

import numpy as np
import pytest
from deap import base, creator, gp
from hypothesis import given, settings
from hypothesis import strategies as st

from evorl_deap.bt import MUTATIONS, compile_bt, cx_bt, decode_tree, gen_bt, mut_bt, tree_height
from evorl_deap.bt.generate import FREE, INNER, WRAPPED, count_dead
from evorl_deap.bt.variation import slot_roles

from .test_generate import thresholds_in_range

if not hasattr(creator, "BTTestFitness"):
    creator.create("BTTestFitness", base.Fitness, weights=(1.0,))
    creator.create("BTTestAgent", gp.PrimitiveTree, fitness=creator.BTTestFitness,
                   learned=None)


def agent(pset, min_=1, max_=4):
    ind = creator.BTTestAgent(gen_bt(pset, min_, max_))
    ind.learned = {"q": np.zeros((50, 2))}
    return ind


def check(tree, pset, max_height, max_size):
    decode_tree(tree, pset)
    assert tree_height(tree) <= max_height
    assert max_size is None or len(tree) <= max_size
    assert thresholds_in_range(tree, pset)
    text = str(tree)
    assert str(gp.PrimitiveTree.from_string(text, pset)) == text
    instinct = compile_bt(tree, pset)
    obs = np.zeros((3, pset.bt_spec.n_features))
    assert [None if a < 0 else a for a in instinct.batch(obs)[0]] == [instinct(o) for o in obs]
    pickle.loads(pickle.dumps(instinct))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       which=st.sampled_from(["cart_pset", "full_pset", "discrete_pset"]),
       max_height=st.integers(3, 8), max_size=st.sampled_from([None, 15, 40]),
       termpb=st.sampled_from([None, 0.1, 0.9]))
def test_variation_keeps_trees_valid(request, seed, which, max_height, max_size, termpb):
    pset = request.getfixturevalue(which)
    random.seed(seed)
    pop = []
    while len(pop) < 6:
        ind = agent(pset, 1, 3)
        if tree_height(ind) <= max_height and (max_size is None or len(ind) <= max_size):
            pop.append(ind)
    for _ in range(5):
        for a, b in zip(pop[::2], pop[1::2]):
            cx_bt(a, b, termpb=termpb, max_height=max_height, max_size=max_size)
        for ind in pop:
            mut_bt(ind, pset, max_height=max_height, max_size=max_size)
        for ind in pop:
            check(ind, pset, max_height, max_size)


def test_in_place_without_copying_attributes(cart_pset):
    random.seed(5)
    a, b = agent(cart_pset, 2, 4), agent(cart_pset, 2, 4)
    la, lb = a.learned, b.learned
    a.fitness.values = (1.0,)
    ra, rb = cx_bt(a, b)
    assert ra is a and rb is b and a.learned is la and b.learned is lb
    (rm,) = mut_bt(a, cart_pset)
    assert rm is a and a.learned is la and a.fitness.values == (1.0,)


def test_variation_changes_trees(cart_pset):
    random.seed(9)
    changed = 0
    for _ in range(50):
        a, b = agent(cart_pset, 2, 4), agent(cart_pset, 2, 4)
        before = (str(a), str(b))
        cx_bt(a, b)
        mut_bt(a, cart_pset)
        changed += (str(a), str(b)) != before
    assert changed >= 40


def run_variation(pset, seed):
    random.seed(seed)
    pop = [agent(pset, 1, 4) for _ in range(10)]
    for _ in range(10):
        for a, b in zip(pop[::2], pop[1::2]):
            cx_bt(a, b, termpb=0.3)
        for ind in pop:
            mut_bt(ind, pset)
    return [str(ind) for ind in pop]


def test_deterministic_under_seed(full_pset):
    assert run_variation(full_pset, 7) == run_variation(full_pset, 7)
    assert run_variation(full_pset, 7) != run_variation(full_pset, 8)


@pytest.mark.parametrize("op", MUTATIONS)
def test_each_operator_applies(full_pset, op):
    random.seed(11)
    changed = 0
    for _ in range(30):
        ind = agent(full_pset, 2, 4)
        before = str(ind)
        mut_bt(ind, full_pset, weights={op: 1.0})
        check(ind, full_pset, 17, None)
        changed += str(ind) != before
    assert changed >= 10


def test_threshold_perturbation_in_feature_units(full_pset):
    random.seed(2)
    tree = creator.BTTestAgent(gp.PrimitiveTree.from_string(
        "selector(sequence(gt(x2, 0.0), a1), a0)", full_pset))
    values = []
    for _ in range(200):
        t = creator.BTTestAgent(tree)
        mut_bt(t, full_pset, weights={"threshold": 1.0}, sigma=0.1)
        values.append(decode_tree(t, full_pset)[2][2])
    # The step's scale is log-uniform in [sigma / 100, sigma] x width: the spread is
    # sqrt(E[scale^2]) = 0.47 sigma x width (4.7 for x2's width 100), and many steps are fine.
    assert 3.0 < np.std(values) < 7.0
    assert np.mean(np.abs(values) < 1.0) > 0.25
    assert all(-50.0 <= v <= 50.0 for v in values)


def test_limits_are_never_exceeded(cart_pset):
    random.seed(4)
    a = creator.BTTestAgent(gp.PrimitiveTree.from_string("a0", cart_pset))
    b = agent(cart_pset, 3, 3)
    cx_bt(a, b, max_height=0)
    assert str(a) == "a0"  # a lone root has no crossover point; nothing fits anyway
    for _ in range(30):
        mut_bt(a, cart_pset, max_height=2, max_size=7, weights={"insert": 1, "subtree": 1})
        assert tree_height(a) <= 2 and len(a) <= 7


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"max_height": -1}, "max_height"), ({"max_size": 0}, "max_size"),
     ({"weights": {"grow": 1}}, "weights"), ({"weights": {"node": 0}}, "weights"),
     ({"sigma": 0}, "sigma"), ({"tries": 0}, "tries"), ({"subtree_height": -2},
                                                         "subtree_height")],
)
def test_mut_bad_input(cart_pset, kwargs, match):
    with pytest.raises(ValueError, match=match):
        mut_bt(agent(cart_pset), cart_pset, **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"max_height": 1.5}, "max_height"), ({"termpb": 1.5}, "termpb"), ({"tries": 0}, "tries"),
     ({"max_size": -3}, "max_size")],
)
def test_cx_bad_input(cart_pset, kwargs, match):
    with pytest.raises(ValueError, match=match):
        cx_bt(agent(cart_pset), agent(cart_pset), **kwargs)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       which=st.sampled_from(["cart_pset", "full_pset", "discrete_pset"]))
def test_variation_adds_no_dead_code(request, seed, which):
    """Generated trees have no dead code, and no crossover or mutation creates any."""
    pset = request.getfixturevalue(which)
    random.seed(seed)
    pop = [agent(pset, 1, 4) for _ in range(6)]
    for _ in range(8):
        for a, b in zip(pop[::2], pop[1::2]):
            cx_bt(a, b, max_height=8)
        for ind in pop:
            mut_bt(ind, pset, max_height=8)
        assert all(count_dead(ind) == 0 for ind in pop), [str(i) for i in pop]


def test_mutation_never_adds_dead_code_to_a_tree_with_some(cart_pset):
    random.seed(9)
    text = "selector(sequence(gt(x3, 0.0), a1), sequence(a0, gt(x2, 0.0)))"
    for op in MUTATIONS:
        for _ in range(30):
            ind = creator.BTTestAgent(gp.PrimitiveTree.from_string(text, cart_pset))
            mut_bt(ind, cart_pset, weights={op: 1.0})
            assert count_dead(ind) <= 3, (op, str(ind))


def test_slot_roles(cart_pset):
    tree = gp.PrimitiveTree.from_string(
        "selector(sequence(gt(x3, 0.0), a1), invert(le(x2, 0.1)))", cart_pset)
    roles = slot_roles(tree)
    by_node = [(node.name, role) for node, role in zip(tree, roles)]
    assert by_node == [("selector", FREE), ("sequence", INNER), ("gt", INNER), ("x3", FREE),
                       (by_node[4][0], FREE), ("a1", FREE), ("invert", FREE),
                       ("le", WRAPPED), ("x2", FREE), (by_node[9][0], FREE)]


def test_insert_wraps_without_dead_code(cart_pset):
    """``insert`` puts an always-claiming subtree last and gives the new composite's other
    children height <= 1 (a condition where an action would be dead)."""
    random.seed(12)
    heights = set()
    for _ in range(200):
        ind = creator.BTTestAgent(gp.PrimitiveTree.from_string("a1", cart_pset))
        mut_bt(ind, cart_pset, weights={"insert": 1.0})
        heights.add(tree_height(ind))
        assert count_dead(ind) == 0, str(ind)
        assert ind[-1].name == "a1", str(ind)
    assert heights == {2}  # composite(condition, a1)
