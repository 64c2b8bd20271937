"""evaluate_generation and the EvaluationPair contract between make_toolbox and the loop."""

import random
import warnings
from functools import partial

import numpy as np
import pytest

from evorl_deap.evolution.dispatch import (
    EvaluationPair,
    evaluate_generation,
    generation_batches,
    map_workers,
)
from evorl_deap.evolution.seeding import derive_seed


def recording_evaluate(inner, seen, individual, seed=None):
    seen.append(None if individual.learned is None else dict(individual.learned))
    return inner(individual, seed=seed)


def recording_seeds(inner, seen, newborns, seeds):
    seen.extend(seeds)
    return inner(newborns, seeds)


def test_make_toolbox_records_its_two_evaluations_as_a_pair(tiny_toolbox):
    tb = tiny_toolbox(batched=True)
    pair = tb.evaluation_pair
    assert isinstance(pair, EvaluationPair)
    assert pair.evaluate is tb.evaluate and pair.evaluate_population is tb.evaluate_population
    assert pair.batch_for(tb) is tb.evaluate_population
    with pytest.raises(AttributeError):
        pair.evaluate = None  # frozen: the record cannot drift from what was registered
    assert not hasattr(tiny_toolbox(batched=False), "evaluation_pair")


def test_the_users_own_batched_evaluation_is_used_without_a_warning(tiny_toolbox):
    tb = tiny_toolbox(batched=True)
    seen = []
    tb.register("evaluate_population", partial(recording_seeds, tb.evaluate_population, seen))
    assert tb.evaluation_pair.batch_for(tb) is tb.evaluate_population
    random.seed(0)
    pop = tb.population(n=5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        counts = evaluate_generation(pop, tb, 2, 11)
    assert seen == [derive_seed(11, 2, i) for i in range(5)]
    assert counts == (5 * 2, sum(ind.stats["train_steps"] for ind in pop),
                      sum(ind.stats["eval_steps"] for ind in pop))
    assert all(ind.learned is not None and ind.fitness.valid for ind in pop)


def test_a_replaced_evaluate_switches_the_pairs_batched_evaluation_off(tiny_toolbox):
    tb = tiny_toolbox(batched=True)
    seen = []
    tb.register("evaluate", partial(recording_evaluate, tb.evaluate, seen))
    with pytest.warns(UserWarning, match="registered again"):
        assert tb.evaluation_pair.batch_for(tb) is None
    random.seed(0)
    pop = tb.population(n=3)
    with pytest.warns(UserWarning, match="registered again"):
        evaluate_generation(pop, tb, 0, 5)
    assert seen == [None, None, None]  # each newborn went through the user's evaluate


def test_a_toolbox_without_a_pair_uses_its_batched_evaluation(tiny_toolbox):
    made = tiny_toolbox(batched=True)
    seen = []

    class Box:  # the entries evaluate_generation reads, and no evaluation_pair
        evaluate = staticmethod(made.evaluate)
        evaluate_population = staticmethod(partial(recording_seeds, made.evaluate_population,
                                                   seen))
        map = staticmethod(map)

    random.seed(0)
    pop = made.population(n=4)
    twin = [made.clone(ind) for ind in pop]
    evaluate_generation(pop, Box, 1, 7)
    evaluate_generation(twin, tiny_toolbox(batched=False), 1, 7)
    assert len(seen) == 4
    assert [ind.fitness.values for ind in pop] == [ind.fitness.values for ind in twin]


@pytest.mark.parametrize(("n", "workers", "sizes"),
                         [(5, 2, [2, 3]), (2, 8, [1, 1]), (6, 3, [2, 2, 2]), (1, 1, [1]),
                          (3, 3, [1, 1, 1]), (0, 2, [])])
def test_generation_batches_cut_contiguous_near_equal_batches(n, workers, sizes):
    jobs = generation_batches(list(range(n)), list(range(10, 10 + n)), 4, workers)
    assert [len(j[2]) for j in jobs] == sizes
    assert [j[1] for j in jobs] == [sum(sizes[:k]) for k in range(len(sizes))]
    assert all(j[0] == 4 for j in jobs)
    assert [x for j in jobs for x in j[2]] == list(range(n))
    assert [s for j in jobs for s in j[3]] == list(range(10, 10 + n))


@pytest.mark.parametrize(("workers", "expected"), [(3, 3), (0, 1), (-2, 1), ("4", 1),
                                                   (np.int64(2), 2), (None, 1)])
def test_map_workers_reads_a_positive_integer_attribute(workers, expected):
    def pmap(fn, xs):
        return map(fn, xs)

    pmap.workers = workers
    assert map_workers(pmap) == expected
    assert map_workers(map) == 1
