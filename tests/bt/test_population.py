"""PopulationInstinct: many instincts ticked at once, each on its own rows
(tests evorl_deap/bt/population.py)."""

from __future__ import annotations

import random

import numpy as np
import pytest
from deap import gp
from hypothesis import given, settings
from hypothesis import strategies as st

from evorl_deap.bt import PopulationInstinct, compile_bt, gen_bt, parse_bt

from .test_compile import random_obs


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), which=st.sampled_from(["cart_pset", "full_pset"]),
       dtype=st.sampled_from([np.float32, np.float64]))
def test_population_instinct_equals_each_instinct(request, seed, which, dtype):
    pset = request.getfixturevalue(which)
    random.seed(seed)
    instincts = [compile_bt(gp.PrimitiveTree(gen_bt(pset, 1, 6)), pset) for _ in range(5)]
    pop = PopulationInstinct(instincts)
    rng = np.random.default_rng(seed)
    obs = random_obs(pset, rng, 40).astype(dtype)
    members = rng.integers(0, 5, 40)
    actions, claimed = pop.batch(obs, members)
    for m in range(5):
        rows = members == m
        want_a, want_c = instincts[m].batch(obs[rows])
        assert actions[rows].tolist() == want_a.tolist()
        assert claimed[rows].tolist() == want_c.tolist()
    tables = [i.decision_table() for i in instincts]
    assert pop.total.tolist() == [t is not None and t.claims_everything for t in tables]
    assert pop.silent.tolist() == [t is not None and t.claims_nothing for t in tables]
    for m in np.flatnonzero(pop.silent):
        assert not claimed[members == m].any()
    keep = rng.random(40) < 0.5
    ticker = pop.ticker(members, obs.shape[1]).select(keep)
    assert ticker.members.tolist() == members[keep].tolist()
    assert ticker.decide(obs[keep]).tolist() == actions[keep].tolist()


@pytest.mark.parametrize("text, total, silent", [
    ("learn", False, True),
    ("selector(sequence(le(x2, 0.0), learn), learn)", False, True),
    ("selector(sequence(le(x2, 0.0), a0), learn)", False, False),
    ("a1", True, False),
])
def test_which_trees_claim_every_step_and_which_none(cart_pset, text, total, silent):
    pop = PopulationInstinct([compile_bt(parse_bt(text, cart_pset), cart_pset)])
    assert (bool(pop.total[0]), bool(pop.silent[0])) == (total, silent)
    obs = random_obs(cart_pset, np.random.default_rng(0), 200)
    _, claimed = pop.batch(obs, np.zeros(200, dtype=np.int64))
    assert claimed.all() if total else not claimed.all()
    assert not claimed.any() if silent else claimed.any()


def test_discrete_observations(discrete_pset):
    instincts = [compile_bt(t, discrete_pset) for t in
                 ("selector(sequence(le(x0, 4.0), a1), a0)", "sequence(gt(x0, 6.0), a1)")]
    obs = np.array([[2], [4], [5], [8], [7], [3]])
    actions, claimed = PopulationInstinct(instincts).batch(obs, np.array([0, 0, 0, 1, 1, 1]))
    assert actions.tolist() == [1, 1, 0, 1, 1, -1]
    assert claimed.tolist() == [True] * 5 + [False]


def test_many_condition_trees_are_ticked_on_their_own(cart_pset):
    text = "a1"
    for i in range(18):
        text = f"selector(sequence(le(x{i % 4}, {0.01 * i}), a0), {text})"
    big = compile_bt(text, cart_pset)
    small = compile_bt("selector(sequence(gt(x2, 0.0), a1), learn)", cart_pset)
    assert big.n_conditions > 16 and big.decision_table() is None
    pop = PopulationInstinct([small, big])
    obs = np.random.default_rng(0).normal(scale=0.2, size=(30, 4)).astype(np.float32)
    members = np.arange(30) % 2
    actions, _ = pop.batch(obs, members)
    assert actions[members == 1].tolist() == big.batch(obs[members == 1])[0].tolist()
    assert actions[members == 0].tolist() == small.batch(obs[members == 0])[0].tolist()


def test_bad_obs(cart_pset):
    pop = PopulationInstinct([compile_bt("a0", cart_pset)])
    with pytest.raises(ValueError, match=r"obs must have shape \(n, n_features\)"):
        pop.batch(np.zeros(4), np.zeros(4, dtype=int))


def test_ticker_refuses_observations_of_another_shape(cart_pset):
    ticker = PopulationInstinct([compile_bt("sequence(gt(x3, 0.0), a1)", cart_pset)]).ticker(
        np.zeros(5, dtype=np.int64), 4)
    assert ticker.decide(np.ones((5, 4))).tolist() == [1] * 5
    for bad in (np.ones((4, 4)), np.ones((5, 3)), np.ones(20)):
        with pytest.raises(ValueError, match=r"obs must have shape \(5, 4\); got"):
            ticker.decide(bad)
