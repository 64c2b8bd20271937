"""evorl_deap.algorithms: DEAP's (mu + lambda) and (mu, lambda) with Evo-RL's guarantees, and
DEAP's own algorithms over a process pool (state kept, or one warning)."""

import inspect
import multiprocessing as mp
import random
import warnings
from functools import partial

import numpy as np
import pytest
from deap import algorithms as deap_algorithms

from evorl_deap import algorithms, make_toolbox
from evorl_deap.evolution.carry import LearnedStateLost
from evorl_deap.evolution.checkpoint import load_checkpoint

TINY = dict(population_size=6, infancy_episodes=2, eval_episodes=4)
ALGORITHMS = pytest.mark.parametrize("algorithm", ["eaMuPlusLambda", "eaMuCommaLambda"])


@pytest.fixture
def toolbox_factory():
    made = []

    def make(**kwargs):
        opts = dict(TINY, **kwargs)
        tb = make_toolbox("CartPole-v0", learner=opts.pop("learner", "q"), rewardless=0.3,
                          seed=3, **opts)
        made.append(tb)
        return tb

    yield make
    for tb in made:
        tb.close()


def run(toolbox, algorithm, ngen=2, mu=4, lambda_=6, **kwargs):
    random.seed(0)
    pop = toolbox.population(n=mu)
    kwargs.setdefault("seed", 11)
    fn = getattr(algorithms, algorithm)
    return fn(pop, toolbox, mu, lambda_, 0.5, 0.3, ngen, verbose=False, **kwargs)


def same_populations(a, b):
    assert [str(x) for x in a] == [str(y) for y in b]
    assert [x.fitness.values for x in a] == [y.fitness.values for y in b]
    for x, y in zip(a, b):
        assert x.learned.keys() == y.learned.keys()
        for k in x.learned:
            np.testing.assert_array_equal(x.learned[k], y.learned[k])


@ALGORITHMS
def test_every_offspring_is_evaluated_and_keeps_its_learned_state(toolbox_factory, algorithm):
    pop, log = run(toolbox_factory(), algorithm)
    assert log.select("gen") == [0, 1, 2]
    assert log.select("nevals") == [4, 6, 6]  # mu, then lambda_ offspring, clones included
    assert log.select("episodes") == [8, 20, 32]  # 2 infancy episodes per evaluation
    assert len(pop) == 4
    assert all(ind.learned is not None and ind.stats for ind in pop)
    for chapter in ("fitness", "instinct", "size"):
        assert set(log.chapters[chapter][0]) >= {"avg", "max"}


@pytest.mark.parametrize("algorithm, selected_from", [("eaMuPlusLambda", 4 + 6),
                                                      ("eaMuCommaLambda", 6)])
def test_survivors_are_selected_as_in_deap(toolbox_factory, algorithm, selected_from):
    tb = toolbox_factory()
    pools = []

    def recording_select(inner, individuals, k):
        pools.append((len(individuals), k))
        return inner(individuals, k)

    tb.register("select", recording_select, tb.select)
    run(tb, algorithm, ngen=2)
    assert pools == [(selected_from, 4), (selected_from, 4)]


@ALGORITHMS
@pytest.mark.parametrize("batched", [True, False], ids=["batched", "single"])
def test_process_pool_gives_the_serial_result(toolbox_factory, algorithm, batched):
    s_pop, s_log = run(toolbox_factory(batched=batched), algorithm)
    tb = toolbox_factory(batched=batched, workers=2)
    p_pop, p_log = run(tb, algorithm)
    assert p_log == s_log
    same_populations(s_pop, p_pop)


def interrupt_at(stop_gen, gen, population, logbook):
    if gen == stop_gen:
        raise KeyboardInterrupt


@ALGORITHMS
def test_resume_after_interrupt_equals_uninterrupted(toolbox_factory, tmp_path, algorithm):
    full_pop, full_log = run(toolbox_factory(), algorithm, ngen=3)
    ckpt = tmp_path / "run.ckpt"
    with pytest.raises(KeyboardInterrupt):
        run(toolbox_factory(), algorithm, ngen=3, checkpoint=ckpt,
            on_generation=partial(interrupt_at, 1))
    assert load_checkpoint(ckpt)["gen"] == 1
    res_pop, res_log = run(toolbox_factory(), algorithm, ngen=3, checkpoint=ckpt, resume=True)
    assert res_log == full_log
    same_populations(full_pop, res_pop)


def test_budget_prices_lambda_offspring(toolbox_factory):
    # generation 0: 4 x 2 = 8 episodes; each later one 6 x 2 = 12: 8, 20, 32, 44 > 40
    _, log = run(toolbox_factory(), "eaMuPlusLambda", ngen=10, budget=40)
    assert log.select("episodes") == [8, 20, 32]


def test_baldwinian_offspring_start_fresh(toolbox_factory):
    tb = toolbox_factory(batched=False)
    ages = []

    def recording_evaluate(inner, individual, seed=None):
        ages.append(None if individual.learned is None else float(individual.learned["age"]))
        return inner(individual, seed=seed)

    tb.register("evaluate", recording_evaluate, tb.evaluate)
    run(tb, "eaMuPlusLambda", ngen=2, inheritance="baldwinian")
    assert ages == [None] * (4 + 6 + 6)


@pytest.mark.parametrize("algorithm, kwargs, match", [
    ("eaMuPlusLambda", dict(mu=0), "mu must be an integer >= 1; got 0"),
    ("eaMuPlusLambda", dict(lambda_=2.5), "lambda_ must be an integer"),
    ("eaMuCommaLambda", dict(mu=6, lambda_=4), r"lambda_ must be >= mu .* mu=6, lambda_=4"),
    ("eaMuPlusLambda", dict(cxpb=0.8, mutpb=0.4), r"cxpb \+ mutpb must be <= 1"),
    ("eaMuPlusLambda", dict(cxpb=-0.1), "cxpb must be in"),
    ("eaMuPlusLambda", dict(ngen=-1), "ngen must be an integer >= 0"),
    ("eaMuCommaLambda", dict(inheritance="darwin"), "inheritance must be one of"),
])
def test_bad_arguments(toolbox_factory, algorithm, kwargs, match):
    tb = toolbox_factory()
    args = dict(mu=4, lambda_=6, cxpb=0.5, mutpb=0.3, ngen=1)
    args.update(kwargs)
    pop = tb.population(n=4)
    with pytest.raises(ValueError, match=match):
        getattr(algorithms, algorithm)(pop, tb, verbose=False, **args)


# DEAP's own algorithms: toolbox.evaluate is called with no seed, through toolbox.map.

def test_stock_eamupluslambda_over_our_pool_keeps_the_learned_state(toolbox_factory):
    tb = toolbox_factory(workers=2)
    random.seed(5)
    pop = tb.population(n=4)
    with warnings.catch_warnings():
        warnings.simplefilter("error", LearnedStateLost)
        pop, log = deap_algorithms.eaMuPlusLambda(pop, tb, 4, 6, 0.5, 0.3, 2, verbose=False)
    assert all(ind.learned is not None for ind in pop)
    assert all(ind.stats and ind.stats["train_episodes"] == 2 for ind in pop)
    assert all(float(ind.learned["age"]) >= 2 for ind in pop)


def test_stock_easimple_over_a_plain_pool_map_warns_once(toolbox_factory):
    tb = toolbox_factory()
    random.seed(5)
    pop = tb.population(n=6)
    with mp.get_context("fork").Pool(2) as pool:
        tb.register("map", pool.map)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("default")
            deap_algorithms.eaSimple(pop, tb, 0.5, 0.2, 2, verbose=False)
    lost = [w for w in caught if issubclass(w.category, LearnedStateLost)]
    assert len(lost) == 1
    text = str(lost[0].message)
    assert "make_toolbox(..., workers=N)" in text and "evorl_deap.algorithms" in text
    assert all(ind.learned is None for ind in pop)  # lost, but said so



@pytest.mark.parametrize("algorithm", ["ea_evorl", "eaMuPlusLambda"])
def test_ours_keep_the_state_over_a_plain_pool_map(toolbox_factory, algorithm):
    def go(tb):
        if algorithm == "ea_evorl":
            random.seed(0)
            return algorithms.ea_evorl(tb.population(n=6), tb, 0.5, 0.2, 2, verbose=False,
                                       seed=11)
        return run(tb, algorithm)

    s_pop, s_log = go(toolbox_factory(batched=False))
    tb = toolbox_factory(batched=False)
    with mp.get_context("fork").Pool(2) as pool:
        tb.register("map", pool.map)
        with warnings.catch_warnings():
            warnings.simplefilter("error", LearnedStateLost)
            p_pop, p_log = go(tb)
    assert p_log == s_log
    same_populations(s_pop, p_pop)


@ALGORITHMS
@pytest.mark.parametrize("learned_mutpb, calls", [(0.0, 0), (1.0, 12)])
def test_learned_state_mutation_is_its_own_step(toolbox_factory, algorithm, learned_mutpb,
                                                calls):
    toolbox = toolbox_factory()
    seen = []
    original = toolbox.mutate_learned

    def counted(ind):
        seen.append(ind.learned is not None)
        return original(ind)

    toolbox.register("mutate_learned", counted)
    run(toolbox, algorithm, learned_mutpb=learned_mutpb)
    assert len(seen) == calls  # once per offspring (2 generations of 6) at probability 1
    assert all(seen)


def test_learned_mutpb_out_of_range_is_refused(toolbox_factory):
    with pytest.raises(ValueError, match="learned_mutpb must be in"):
        run(toolbox_factory(), "eaMuPlusLambda", learned_mutpb=1.5)



@ALGORITHMS
def test_the_run_keywords_are_ea_evorls_and_no_other(toolbox_factory, algorithm):
    """Every run keyword of ea_evorl reaches the loop (trust_checkpoint included); an unknown
    one is refused in one line naming the allowed ones."""
    params = inspect.signature(algorithms.ea_evorl).parameters.values()
    run_keywords = [p.name for p in params if p.kind is p.KEYWORD_ONLY
                    and p.name not in ("learned_mutpb", "elitism")]
    with pytest.raises(TypeError) as info:
        run(toolbox_factory(), algorithm, patience=3)
    assert str(info.value) == (f"unknown keyword(s) ['patience']; allowed: learned_mutpb and "
                               f"ea_evorl's {run_keywords}")
    _, log = run(toolbox_factory(), algorithm, ngen=1, trust_checkpoint=True,
                 stop_when_solved=False, checkpoint_every=1)
    assert log.select("gen") == [0, 1]
