"""Learned state across processes: carried back by our maps, or one warning (carry.py)."""

import copy
import multiprocessing as mp
import pickle
import warnings

import pytest

from evorl_deap.evolution.carry import (
    Carried,
    FitnessValues,
    LearnedStateLost,
    carry_call,
    write_back,
)
from evorl_deap.evolution.parallel import ProcessMap


class Thing:
    def __init__(self, n):
        self.n = n
        self.learned = None
        self.stats = None


def learn(thing):
    thing.learned = {"n": thing.n}
    thing.stats = {"twice": 2 * thing.n}
    return FitnessValues((float(thing.n),))


def test_in_one_process_fitness_values_stay_quiet():
    values = FitnessValues((1.5, 2.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error", LearnedStateLost)
        for copied in (pickle.loads(pickle.dumps(values)), copy.deepcopy(values)):
            assert copied == (1.5, 2.0) and type(copied) is FitnessValues


def test_from_another_process_they_arrive_as_a_plain_tuple_with_a_warning():
    with mp.get_context("fork").Pool(1) as pool:
        with pytest.warns(LearnedStateLost, match="does not bring the learned state back"):
            got = pool.apply(FitnessValues, ((3.0,),))
    assert got == (3.0,) and type(got) is tuple


@pytest.mark.parametrize("item, expected", [
    (Thing(4), Carried((4.0,), True, {"n": 4}, {"twice": 8})),
    (4, Carried(4, False)),
])
def test_carry_call_table(item, expected):
    fn = learn if isinstance(item, Thing) else (lambda x: x)
    got = carry_call(fn, item)
    assert got == expected and type(got.value) is type(expected.value)


def test_write_back_sets_state_on_the_callers_items():
    items = [Thing(1), Thing(2), 7]
    carried = [Carried((1.0,), True, {"n": 1}, {"a": 1}), Carried((2.0,), False), Carried(7, False)]
    assert write_back(items, carried) == [(1.0,), (2.0,), 7]
    assert (items[0].learned, items[0].stats) == ({"n": 1}, {"a": 1})
    assert (items[1].learned, items[1].stats) == (None, None)


@pytest.mark.parametrize("start_method", ["fork", "spawn"])
def test_process_map_brings_the_state_back(start_method):
    items = [Thing(n) for n in range(4)]
    with warnings.catch_warnings():
        warnings.simplefilter("error", LearnedStateLost)
        with ProcessMap(2, start_method) as pmap:
            values = pmap(learn, items)
    assert values == [(float(n),) for n in range(4)]
    assert [t.learned for t in items] == [{"n": n} for n in range(4)]
    assert [t.stats for t in items] == [{"twice": 2 * n} for n in range(4)]
