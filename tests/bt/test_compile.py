"""compile_bt / Instinct: both faces against the reference semantics (evorl_deap/bt/compile.py)."""

from __future__ import annotations

import pickle
import random

import numpy as np
import pytest
from deap import gp
from hypothesis import given, settings
from hypothesis import strategies as st

from evorl_deap.bt import compile_bt, gen_bt, make_pset, tick
from evorl_deap.bt.nodes import NODES, Action, Learn


def reference(tree, pset):
    """Reference nodes built from the prefix list (no eval), row by row of the node table."""
    spec = pset.bt_spec
    stack = []
    for node in reversed(tree):
        if node.name in ("le", "gt"):
            feature, thr = stack.pop(), stack.pop()
            stack.append(NODES[node.name](feature, thr))
        elif node.ret is float:
            stack.append(node.value)
        elif node.name in spec.feature_names:
            stack.append(spec.feature_names.index(node.name))
        elif node.name == "learn":
            stack.append(Learn())
        elif node.arity == 0:
            stack.append(Action(int(node.name[1:])))
        else:
            kids = [stack.pop() for _ in range(node.arity)]
            stack.append(NODES[node.name](*kids))
    return stack[0]


def random_obs(pset, rng, n):
    spec = pset.bt_spec
    lo = np.array([r[0] for r in spec.ranges])
    hi = np.array([r[1] for r in spec.ranges])
    obs = rng.uniform(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo), size=(n, spec.n_features))
    if spec.discrete_obs:
        return np.round(obs).astype(np.int64)
    # put some observations exactly on thresholds: the edge of le/gt
    return obs


@settings(max_examples=120, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       which=st.sampled_from(["cart_pset", "full_pset", "discrete_pset"]),
       dtype=st.sampled_from([np.float32, np.float64]))
def test_scalar_batched_reference_agree(request, seed, which, dtype):
    pset = request.getfixturevalue(which)
    random.seed(seed)
    rng = np.random.default_rng(seed)
    for _ in range(8):
        tree = gp.PrimitiveTree(gen_bt(pset, 0, 5))
        instinct = compile_bt(tree, pset)
        obs = random_obs(pset, rng, 40)
        if not pset.bt_spec.discrete_obs:
            obs = obs.astype(dtype)
            thr = [n.value for n in tree if n.ret is float]
            if thr:  # observations exactly on (float32-rounded) thresholds
                obs[:5, :] = np.asarray(rng.choice(thr, size=(5, obs.shape[1])), dtype=dtype)
        actions, claimed = instinct.batch(obs)
        assert actions.dtype == np.int64 and claimed.dtype == bool
        assert actions.shape == claimed.shape == (len(obs),)
        root = reference(tree, pset)
        for row, a, c in zip(obs, actions, claimed):
            scalar = instinct(row)
            assert scalar == tick(root, row.tolist())[1]
            assert (scalar is not None) == c and (a == -1 if scalar is None else a == scalar)
        clone = pickle.loads(pickle.dumps(instinct))
        assert clone.batch(obs)[0].tolist() == actions.tolist()


TABLE = [
    ("selector(sequence(gt(x2, 0.0), a1), a0)", [0, 0, 0.1, 0], 1),
    ("selector(sequence(gt(x2, 0.0), a1), a0)", [0, 0, 0.0, 0], 0),
    ("sequence(le(x0, 0.5), a1)", [1.0, 0, 0, 0], None),
    ("selector(learn, a1)", [0, 0, 0, 0], None),
    ("sequence(a1, a0)", [0, 0, 0, 0], 1),
    ("invert(sequence(gt(x3, 1.0), a0))", [0, 0, 0, 2.0], 0),
    ("selector(invert(le(x1, 0.0)), a1)", [0, -1.0, 0, 0], 1),
    ("selector(invert(le(x1, 0.0)), a1)", [0, 1.0, 0, 0], None),
]


@pytest.mark.parametrize(("text", "obs", "expected"), TABLE)
def test_decision_table(cart_pset, text, obs, expected):
    instinct = compile_bt(text, cart_pset)
    assert instinct(obs) == expected
    assert instinct(tuple(obs)) == expected
    assert instinct(np.asarray(obs, dtype=np.float32)) == expected
    actions, claimed = instinct.batch(np.asarray([obs]))
    assert actions[0] == (-1 if expected is None else expected) and claimed[0] == (
        expected is not None)


def test_nan_agrees(cart_pset):
    instinct = compile_bt("selector(sequence(gt(x2, 0.0), a1), sequence(le(x2, 0.0), a0))",
                          cart_pset)
    obs = np.array([[0, 0, np.nan, 0], [np.inf, 0, 1.0, -np.inf]])
    assert [instinct(o) for o in obs] == [None, 1]
    assert instinct.batch(obs)[0].tolist() == [-1, 1]


def nested(depth, pset):
    text = "a1"
    for k in range(depth):
        text = f"selector(sequence(gt(x{k % 4}, {k / 1000!r}), {text}), " \
               f"invert(le(x{(k + 1) % 4}, 0.0)))"
    return gp.PrimitiveTree.from_string(text, pset)


def test_deep_tree_compiles(cart_pset):
    tree = nested(400, cart_pset)  # gp.compile fails far sooner
    instinct = compile_bt(tree, cart_pset)
    root = reference(tree, cart_pset)
    rng = np.random.default_rng(0)
    obs = rng.uniform(-0.5, 0.5, size=(30, 4))
    assert [instinct(o) for o in obs] == [tick(root, o.tolist())[1] for o in obs]
    actions, claimed = instinct.batch(obs)
    assert [None if a < 0 else a for a in actions] == [instinct(o) for o in obs]
    pickle.loads(pickle.dumps(instinct))


def test_many_conditions_use_masked_path(cart_pset):
    tree = nested(14, cart_pset)  # 18 distinct conditions: beyond the lookup table
    instinct = compile_bt(tree, cart_pset)
    assert instinct.n_conditions > 16
    obs = np.random.default_rng(1).uniform(-0.05, 0.05, size=(200, 4))
    actions, _ = instinct.batch(obs)
    assert [None if a < 0 else a for a in actions] == [instinct(o) for o in obs]


def test_discrete_obs(discrete_pset):
    instinct = compile_bt("selector(sequence(le(x0, 4.0), a1), a0)", discrete_pset)
    assert [instinct(x) for x in (2, np.int64(4), 5)] == [1, 1, 0]
    assert instinct.batch(np.array([2, 4, 5, 8]))[0].tolist() == [1, 1, 0, 0]


def test_multidim_box_obs():
    from gymnasium import spaces
    pset = make_pset((spaces.Box(-1, 1, (2, 2)), spaces.Discrete(2)))
    instinct = compile_bt("selector(sequence(gt(x3, 0.0), a1), a0)", pset)
    assert instinct(np.array([[0, 0], [0, 0.5]])) == 1
    assert instinct.batch(np.zeros((3, 2, 2)))[0].tolist() == [0, 0, 0]


@pytest.mark.parametrize("obs", [[0.0, 0.0], np.zeros(5), np.zeros((2, 4)), ["a"] * 4])
def test_wrong_obs(cart_pset, obs):
    instinct = compile_bt("selector(sequence(gt(x2, 0.0), a1), a0)", cart_pset)
    with pytest.raises(ValueError, match="obs"):
        instinct(obs)


@pytest.mark.parametrize("obs", [np.zeros(4), np.zeros((3, 5)), np.zeros((2, 2, 2))])
def test_wrong_batch_obs(cart_pset, obs):
    instinct = compile_bt("a0", cart_pset)
    with pytest.raises(ValueError, match="obs"):
        instinct.batch(obs)


def test_tree_from_another_pset(cart_pset, full_pset):
    random.seed(3)
    foreign = gp.PrimitiveTree.from_string("selector(sequence(gt(x2, 0.0), a2), a0)",
                                           full_pset)
    with pytest.raises(ValueError, match="another pset"):
        compile_bt(foreign, cart_pset)
    plain = gp.PrimitiveSet("main", 1)
    plain.addPrimitive(max, 2)
    with pytest.raises(ValueError, match="another pset"):
        compile_bt(gp.PrimitiveTree.from_string("max(ARG0, ARG0)", plain), cart_pset)
    with pytest.raises(ValueError, match="incomplete"):
        compile_bt(gp.PrimitiveTree([cart_pset.mapping["sequence"]]), cart_pset)
    with pytest.raises(ValueError, match="pset"):
        compile_bt(foreign, plain)


def apply_table(d, obs):
    """Decisions from a DecisionTable alone, as its docstring defines them."""
    t = obs.dtype.type
    bits = d.signs[t] * obs[:, d.features] < d.bounds[t]
    codes = (bits.astype(np.int64) << np.arange(d.n_conditions)).sum(axis=1)
    return d.table[codes]


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), dtype=st.sampled_from([np.float32, np.float64]))
def test_decision_table_defines_the_batched_face(cart_pset, seed, dtype):
    random.seed(seed)
    rng = np.random.default_rng(seed)
    for _ in range(6):
        tree = gp.PrimitiveTree(gen_bt(cart_pset, 0, 5))
        instinct = compile_bt(tree, cart_pset)
        d = instinct.decision_table()
        assert d.n_conditions == instinct.n_conditions
        obs = random_obs(cart_pset, rng, 40).astype(dtype)
        thr = [n.value for n in tree if n.ret is float]
        if thr:  # on the (float32-rounded) thresholds: the edge of le / gt
            obs[:5, :] = np.asarray(rng.choice(thr, size=(5, 4)), dtype=dtype)
        np.testing.assert_array_equal(apply_table(d, obs), instinct.batch(obs)[0])
        assert d.claims_everything == bool((d.table >= 0).all())


def test_decision_table_is_none_beyond_16_conditions(cart_pset):
    assert compile_bt(nested(14, cart_pset), cart_pset).decision_table() is None
    always = compile_bt(gp.PrimitiveTree.from_string("a1", cart_pset), cart_pset)
    d = always.decision_table()
    assert d.n_conditions == 0 and d.claims_everything and d.table.tolist() == [1]


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_loops_need_no_bound(full_pset, seed):
    """Stateless ticks: ``repeat(c)`` decides as ``c`` and ``until_fail(c)`` as
    ``invert(c)``, with the same status, on every face."""
    random.seed(seed)
    rng = np.random.default_rng(seed)
    for _ in range(6):
        child = str(gp.PrimitiveTree(gen_bt(full_pset, 0, 4)))
        obs = random_obs(full_pset, rng, 30)
        for loop, same in ((f"repeat({child})", child),
                           (f"until_fail({child})", f"invert({child})")):
            a, b = (gp.PrimitiveTree.from_string(t, full_pset) for t in (loop, same))
            fa, fb = compile_bt(a, full_pset), compile_bt(b, full_pset)
            assert fa.batch(obs)[0].tolist() == fb.batch(obs)[0].tolist()
            ra, rb = reference(a, full_pset), reference(b, full_pset)
            for row in obs:
                assert fa(row) == fb(row)
                assert tick(ra, row.tolist())[:2] == tick(rb, row.tolist())[:2]


def test_scalar_tick_is_the_scalar_face_on_plain_values(cart_pset):
    instinct = compile_bt("selector(sequence(gt(x2, 0.0), a1), sequence(le(x0, 0.5), learn))",
                          cart_pset)
    for obs, want in (([0, 0, 0.1, 0], 1), ([0, 0, -0.1, 0], None), ([1, 0, -0.1, 0], None)):
        code = instinct.scalar_tick(*obs)
        assert (None if code < 0 else code) == want == instinct(obs)
