import random
from functools import partial

import numpy as np
import pytest
from deap import tools

from evorl_deap.evolution import ea_evorl
from evorl_deap.evolution.checkpoint import CheckpointError, load_checkpoint
from evorl_deap.evolution.dispatch import map_workers
from evorl_deap.evolution.evaluate import EvaluationError
from evorl_deap.evolution.loop import same_agent
from evorl_deap.evolution.parallel import ProcessMap


def run(toolbox, ngen=2, **kwargs):
    random.seed(0)
    pop = toolbox.population(n=toolbox.settings.params.population_size)
    s = toolbox.settings.params
    kwargs.setdefault("seed", 11)
    hof = kwargs.pop("halloffame", None)
    return ea_evorl(pop, toolbox, s.cxpb, s.mutpb, ngen, halloffame=hof, verbose=False, **kwargs)


BOTH_MODES = pytest.mark.parametrize("batched", [True, False], ids=["batched", "single"])


def same_populations(a, b):
    assert [str(x) for x in a] == [str(y) for y in b]
    assert [x.fitness.values for x in a] == [y.fitness.values for y in b]
    for x, y in zip(a, b):
        assert x.learned.keys() == y.learned.keys()
        for k in x.learned:
            np.testing.assert_array_equal(x.learned[k], y.learned[k])


def test_logbook_columns_and_budget_units(tiny_toolbox):
    tb = tiny_toolbox()
    pop, log = run(tb, ngen=2)
    assert log.select("gen") == [0, 1, 2]
    assert log.select("nevals") == [6, 6, 6]  # every individual is newborn, every generation
    assert log.select("episodes") == [12, 24, 36]  # 6 individuals x 2 infancy episodes
    steps = log.select("steps")
    assert steps[0] > 0 and steps == sorted(steps)
    for chapter in ("fitness", "instinct", "size"):
        assert set(log.chapters[chapter][0]) >= {"avg", "max"}
    assert all(float(ind.learned["age"]) > 0 for ind in pop)


@BOTH_MODES
def test_same_seed_same_logbook(tiny_toolbox, batched):
    a_pop, a_log = run(tiny_toolbox(batched=batched))
    b_pop, b_log = run(tiny_toolbox(batched=batched))
    assert a_log == b_log
    same_populations(a_pop, b_pop)


@BOTH_MODES
@pytest.mark.parametrize("start_method", ["fork", "spawn"])
def test_process_pool_gives_the_serial_result(tiny_toolbox, start_method, batched):
    s_pop, s_log = run(tiny_toolbox(batched=batched))
    tb = tiny_toolbox(batched=batched)
    with ProcessMap(2, start_method) as pmap:
        tb.register("map", pmap)
        assert map_workers(tb.map) == 2  # DEAP's register keeps the map's attributes
        p_pop, p_log = run(tb)
    assert p_log == s_log
    same_populations(s_pop, p_pop)


def recording_evaluate(inner, seen, individual, seed=None):
    seen.append(None if individual.learned is None else dict(individual.learned))
    return inner(individual, seed=seed)


def recording_population(inner, seen, newborns, seeds):
    seen.extend(None if nb.learned is None else dict(nb.learned) for nb in newborns)
    return inner(newborns, seeds)


@BOTH_MODES
@pytest.mark.parametrize("inheritance", ["lamarckian", "baldwinian"])
def test_inheritance(tiny_toolbox, inheritance, batched):
    tb = tiny_toolbox(batched=batched)
    seen = []
    if batched:
        tb.register("evaluate_population",
                    partial(recording_population, tb.evaluate_population, seen))
    else:
        tb.register("evaluate", partial(recording_evaluate, tb.evaluate, seen))
    pop, _ = run(tb, ngen=1, inheritance=inheritance)
    born_gen1 = seen[6:]
    assert len(born_gen1) == 6
    if inheritance == "lamarckian":
        # Parents trained 2 episodes each; clones and children start from their (merged) state.
        assert all(s is not None and float(s["age"]) == 2.0 for s in born_gen1)
        assert all(float(ind.learned["age"]) == 4.0 for ind in pop)
    else:
        assert all(s is None for s in born_gen1)
        assert all(float(ind.learned["age"]) == 2.0 for ind in pop)


@pytest.mark.parametrize("batched", [True, False])
def test_hall_of_fame_keeps_learned_state(tiny_toolbox, batched):
    hof = tools.HallOfFame(2, similar=same_agent)
    pop, _ = run(tiny_toolbox(batched=batched), ngen=2, halloffame=hof)
    assert len(hof) == 2 and all(h.learned is not None for h in hof)
    best = max(pop, key=lambda ind: ind.fitness.values)
    assert hof[0].fitness.values >= best.fitness.values
    assert hof[0].learned is not best.learned  # a copy, not a reference


def test_same_agent_compares_tree_and_learned_state(tiny_toolbox):
    tb = tiny_toolbox()
    a = tb.individual()
    b = tb.clone(a)
    assert same_agent(a, b)
    a.learned = {"q": np.zeros(3)}
    assert not same_agent(a, b)
    b.learned = {"q": np.zeros(3)}
    assert same_agent(a, b)
    b.learned = {"q": np.ones(3)}
    assert not same_agent(a, b)


def test_elitism_keeps_the_best_tree(tiny_toolbox):
    tb = tiny_toolbox()
    seen = []

    def on_gen(gen, population, logbook):
        seen.append([(str(ind), ind.fitness.values) for ind in population])

    run(tb, ngen=2, elitism=1, on_generation=on_gen)
    for prev, cur in zip(seen, seen[1:]):
        best = max(prev, key=lambda t: t[1])[0]
        assert best in [t for t, _ in cur]


def interrupt_at(gen_to_stop, gen, population, logbook):
    if gen == gen_to_stop:
        raise KeyboardInterrupt


@BOTH_MODES
def test_resume_after_interrupt_equals_uninterrupted(tiny_toolbox, tmp_path, batched):
    full_pop, full_log = run(tiny_toolbox(batched=batched), ngen=3)
    ckpt = tmp_path / "run.ckpt"
    with pytest.raises(KeyboardInterrupt):
        run(tiny_toolbox(batched=batched), ngen=3, checkpoint=ckpt,
            on_generation=partial(interrupt_at, 1))
    assert load_checkpoint(ckpt)["gen"] == 1
    res_pop, res_log = run(tiny_toolbox(batched=batched), ngen=3, checkpoint=ckpt, resume=True)
    assert res_log == full_log
    same_populations(full_pop, res_pop)


def test_resume_from_another_configuration_is_refused(tiny_toolbox, tmp_path):
    ckpt = tmp_path / "run.ckpt"
    run(tiny_toolbox(), ngen=1, checkpoint=ckpt)
    with pytest.raises(CheckpointError, match="another configuration"):
        run(tiny_toolbox(rewardless=0.1), ngen=2, checkpoint=ckpt, resume=True)


def failing_evaluate(inner, fail_gen, individual, seed=None):
    age = 0 if individual.learned is None else float(individual.learned["age"])
    if age >= 2 * fail_gen:
        raise RuntimeError("boom")
    return inner(individual, seed=seed)


def failing_population(inner, fail_gen, newborns, seeds):
    for i, nb in enumerate(newborns):
        if nb.learned is not None and float(nb.learned["age"]) >= 2 * fail_gen:
            exc = RuntimeError("boom")
            exc.member = i
            raise exc
    return inner(newborns, seeds)


@BOTH_MODES
def test_worker_exception_names_generation_and_tree(tiny_toolbox, tmp_path, batched):
    tb = tiny_toolbox(batched=batched)
    if batched:
        tb.register("evaluate_population",
                    partial(failing_population, tb.evaluate_population, 2))
    else:
        tb.register("evaluate", partial(failing_evaluate, tb.evaluate, 2))
    ckpt = tmp_path / "run.ckpt"
    with ProcessMap(2, "fork") as pmap:
        tb.register("map", pmap)
        with pytest.raises(EvaluationError, match=r"generation 2, individual \d+ \(.+\): "
                                                   r"RuntimeError: boom"):
            run(tb, ngen=3, checkpoint=ckpt)
    assert load_checkpoint(ckpt)["gen"] == 1


def test_batched_and_single_modes_give_one_logbook(tiny_toolbox):
    b_pop, b_log = run(tiny_toolbox(batched=True))
    s_pop, s_log = run(tiny_toolbox(batched=False))
    assert b_log == s_log
    same_populations(b_pop, s_pop)


def test_budget_stops_before_exceeding(tiny_toolbox):
    _, log = run(tiny_toolbox(), ngen=10, budget=40)
    assert log.select("episodes")[-1] == 36  # 3 generations of 12; a 4th would pass 40


def test_bad_arguments(tiny_toolbox):
    tb = tiny_toolbox()
    pop = tb.population(n=2)
    for kwargs, match in [
        (dict(cxpb=1.5), "cxpb"),
        (dict(inheritance="darwin"), "inheritance"),
        (dict(elitism=5), "elitism"),
        (dict(budget=0), "budget"),
    ]:
        args = dict(cxpb=0.5, mutpb=0.1, ngen=1)
        args.update(kwargs)
        with pytest.raises(ValueError, match=match):
            ea_evorl(pop, tb, args.pop("cxpb"), args.pop("mutpb"), args.pop("ngen"), **args)
    with pytest.raises(ValueError, match="population"):
        ea_evorl([], tb, 0.5, 0.1, 1)




def recording_trees(inner, seen, newborns, seeds):
    seen.extend((str(nb), nb.learned) for nb in newborns)
    return inner(newborns, seeds)


def parents_and_newborns(tb, **kwargs):
    """Gen-0 agents after their lives, and the gen-1 newborns: ``[(tree, learned state)]``."""
    parents, seen = [], []
    inner = tb.evaluate_population
    tb.register("evaluate_population", partial(recording_trees, inner, seen))

    def keep_parents(gen, population, logbook):
        if gen == 0:
            parents.extend((str(ind), ind.learned) for ind in population)

    run(tb, ngen=1, on_generation=keep_parents, **kwargs)
    return parents, seen[len(parents):]


def parent_of(tree, state, parents):
    """The parent a newborn was cloned from: same tree, same visit counts (a learned-state
    mutation changes Q-values only; every parent trained on its own seed)."""
    found = [p for t, p in parents if t == tree and np.array_equal(p["visits"], state["visits"])]
    assert found, f"no parent has the tree {tree} and these visits"
    return found[0]


def test_learned_state_mutates_in_a_fifth_of_children_when_trees_never_mutate(tiny_toolbox):
    tb = tiny_toolbox(population_size=100, infancy_episodes=1, eval_episodes=1, cxpb=0.0,
                      mutpb=0.0)
    assert tb.mutate_learned.keywords["indpb"] == 0.1
    parents, newborns = parents_and_newborns(tb, learned_mutpb=0.2)
    assert len(newborns) == 100
    shares = []
    for tree, state in newborns:
        changed = state["q"] != parent_of(tree, state, parents)["q"]
        if changed.any():
            shares.append(changed.mean())
    assert 8 <= len(shares) <= 32  # binomial(100, 0.2): mean 20, sd 4
    assert all(0.06 < s < 0.14 for s in shares)  # each element with probability 0.1
    assert abs(np.mean(shares) - 0.1) < 0.01


def test_tree_mutation_leaves_learned_states_alone(tiny_toolbox):
    tb = tiny_toolbox(population_size=20, infancy_episodes=1, eval_episodes=1, cxpb=0.0,
                      mutpb=1.0)
    parents, newborns = parents_and_newborns(tb, learned_mutpb=0.0)
    states = [p for _, p in parents]
    assert sum(tree not in {t for t, _ in parents} for tree, _ in newborns) > 10
    for _, state in newborns:  # every inherited state is exactly one parent's
        assert any(np.array_equal(state["q"], p["q"]) and
                   np.array_equal(state["visits"], p["visits"]) for p in states)


def test_ea_only_toolbox_has_no_learned_mutation(tiny_toolbox):
    tb = tiny_toolbox(learner=None)
    assert not hasattr(tb, "mutate_learned")
    pop, log = run(tb, ngen=1, learned_mutpb=0.2)
    assert all(ind.learned is None for ind in pop)


def test_bad_learned_mutpb(tiny_toolbox):
    tb = tiny_toolbox()
    with pytest.raises(ValueError, match="learned_mutpb must be in"):
        ea_evorl(tb.population(n=2), tb, 0.5, 0.1, 1, learned_mutpb=1.2)
