"""gen_bt: validity, limits, determinism, thresholds in range (evorl_deap/bt/generate.py)."""

from __future__ import annotations

import random
from functools import partial

import pytest
from deap import gp
from hypothesis import given, settings
from hypothesis import strategies as st

from evorl_deap.bt import Behaviour, Feature, decode_tree, gen_bt, tree_height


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
