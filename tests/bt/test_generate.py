"""gen_bt: validity, limits, determinism, thresholds in range (evorl_deap/bt/generate.py)."""

from __future__ import annotations

import random
from functools import partial

import numpy as np
import pytest
from deap import gp
from hypothesis import given, settings
from hypothesis import strategies as st

from evorl_deap.bt import Behaviour, Feature, decode_tree, gen_bt, tree_height
from evorl_deap.bt.generate import count_dead, draw_threshold
from evorl_deap.bt.nodes import DECORATORS


def thresholds_in_range(tree, pset):
    spec = pset.bt_spec
    for op in decode_tree(tree, pset):
        if op[0] in ("le", "gt"):
            lo, hi = spec.ranges[op[1]]
            if not lo <= op[2] <= hi:
                return False
            if spec.discrete_obs and op[2] != int(op[2]):
                return False
    return True


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), min_=st.integers(0, 3), extra=st.integers(0, 3),
       which=st.sampled_from(["cart_pset", "full_pset", "discrete_pset"]))
def test_generated_trees_are_valid(request, seed, min_, extra, which):
    pset = request.getfixturevalue(which)
    random.seed(seed)
    for _ in range(10):
        tree = gp.PrimitiveTree(gen_bt(pset, min_, min_ + extra))
        assert tree_height(tree) <= min_ + extra
        assert thresholds_in_range(tree, pset)
        text = str(tree)
        assert str(gp.PrimitiveTree.from_string(text, pset)) == text


def test_deterministic_under_seed(full_pset):
    def draw():
        random.seed(42)
        return [str(gp.PrimitiveTree(gen_bt(full_pset, 1, 5))) for _ in range(30)]

    assert draw() == draw()


def test_min_height_reached_with_composites(cart_pset):
    random.seed(0)
    heights = [tree_height(gen_bt(cart_pset, 3, 3)) for _ in range(50)]
    assert min(heights) >= 3 and max(heights) == 3


def test_lone_slots_for_mut_uniform(cart_pset):
    random.seed(1)
    (feature,) = gen_bt(cart_pset, 0, 2, type_=Feature)
    assert feature.name in cart_pset.bt_spec.feature_names
    (thr,) = gen_bt(cart_pset, 0, 2, type_=float)
    assert thr.ret is float and isinstance(thr.value, float)
    assert gen_bt(cart_pset, 0, 0, type_=Behaviour)[0].arity == 0
    tree = gp.PrimitiveTree(gen_bt(cart_pset, 2, 4))
    for _ in range(50):
        (tree,) = gp.mutUniform(tree, expr=partial(gen_bt, min_=0, max_=2), pset=cart_pset)
        decode_tree(tree, cart_pset)


@pytest.mark.parametrize(
    ("min_", "max_", "match"),
    [(3, 2, "min_ must be <= max_"), (-1, 2, "min_"), (0, -1, "max_"), (0, 1.5, "max_")],
)
def test_bad_limits(cart_pset, min_, max_, match):
    with pytest.raises(ValueError, match=match):
        gen_bt(cart_pset, min_, max_)


def test_bad_type_and_pset(cart_pset):
    with pytest.raises(ValueError, match="type_"):
        gen_bt(cart_pset, 0, 2, type_=int)
    with pytest.raises(ValueError, match="pset"):
        gen_bt(gp.PrimitiveSet("main", 1), 0, 2)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), min_=st.integers(0, 3), extra=st.integers(0, 4),
       which=st.sampled_from(["cart_pset", "full_pset", "discrete_pset"]))
def test_generated_trees_have_no_dead_code(request, seed, min_, extra, which):
    pset = request.getfixturevalue(which)
    random.seed(seed)
    for _ in range(10):
        tree = gp.PrimitiveTree(gen_bt(pset, min_, min_ + extra))
        assert count_dead(tree) == 0, str(tree)
        names = [node.name for node in tree]
        for i, node in enumerate(tree):
            if node.name in DECORATORS:
                child = tree[i + 1]
                assert child.arity > 0 and child.name not in DECORATORS, str(tree)
        if min_ + extra >= 2:
            assert {"le", "gt"} & set(names), str(tree)
            assert any(n.arity == 0 and n.ret is Behaviour for n in tree), str(tree)


@pytest.mark.parametrize(
    ("text", "dead"),
    [
        ("sequence(gt(x3, 0.0), a1)", 0),
        ("sequence(a1, gt(x3, 0.0))", 3),  # the condition after a claim never matters
        ("selector(a0, sequence(gt(x3, 0.0), a1))", 5),
        ("invert(a1)", 1),  # invert of an action is the action
        ("selector(invert(a1), a0)", 2),
        ("sequence(selector(gt(x0, 0.0), a1), a0)", 0),
        ("selector(sequence(gt(x3, 0.0), a1), a0)", 0),
        ("selector(selector(a1, a0), a0)", 2),
    ],
)
def test_count_dead_table(cart_pset, text, dead):
    assert count_dead(gp.PrimitiveTree.from_string(text, cart_pset)) == dead


def test_count_dead_parallel(full_pset):
    tree = gp.PrimitiveTree.from_string("parallel_one(a1, gt(x0, 0.0))", full_pset)
    assert count_dead(tree) == 3
    tree = gp.PrimitiveTree.from_string("parallel_one(gt(x0, 0.0), a1)", full_pset)
    assert count_dead(tree) == 3  # only a status, and the tick is claimed anyway
    tree = gp.PrimitiveTree.from_string(
        "parallel_all(sequence(gt(x0, 0.0), a1), selector(le(x1, 1.0), a2))", full_pset)
    assert count_dead(tree) == 0


def test_thresholds_center_biased_inside_range(cart_pset):
    """Triangular draws: inside the range, mean at the middle, the middle half of the range
    holds 3/4 of the draws (uniform: 1/2)."""
    random.seed(3)
    spec = cart_pset.bt_spec
    lo, hi = spec.ranges[3]
    values = np.array([draw_threshold(spec, 3) for _ in range(4000)])
    assert values.min() >= lo and values.max() <= hi
    assert abs(values.mean() - (lo + hi) / 2) < 0.05 * (hi - lo)
    middle = np.mean(np.abs(values - (lo + hi) / 2) < (hi - lo) / 4)
    assert 0.70 < middle < 0.80


def test_discrete_thresholds_are_integers_in_range(discrete_pset):
    random.seed(5)
    spec = discrete_pset.bt_spec
    values = {draw_threshold(spec, 0) for _ in range(500)}
    assert values == {2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0}  # every integer, edges included


def test_behaviour_trees_reach_height_two(cart_pset):
    """Height 2 is the least a tree needs to both test and act, so ``min_`` below 2 is lifted
    when ``max_`` allows it; ``max_`` below 2 is kept."""
    random.seed(6)
    heights = {tree_height(gen_bt(cart_pset, 0, 3)) for _ in range(100)}
    assert heights == {2, 3}
    assert {tree_height(gen_bt(cart_pset, 0, 1)) for _ in range(50)} <= {0, 1}
