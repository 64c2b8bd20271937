import pickle

import numpy as np
import pytest
from deap import base, creator

from evorl_deap.evolution.toolbox import (
    PRESETS,
    EvoRLFitness,
    EvoRLIndividual,
    evolve,
    make_toolbox,
)
from evorl_deap.learners import DQNLearner, QLearner


def test_paper_preset_has_the_papers_evolutionary_settings():
    p = PRESETS["paper"]
    assert (p.tournsize, p.cxpb, p.mutpb, p.learned_mutpb, p.learned_indpb) == (
        3, 0.5, 0.15, 0.2, 0.1)
    assert (p.population_size, p.infancy_episodes, p.eval_episodes) == (30, 10, 100)
    assert (p.ngen + 1) * p.population_size * p.infancy_episodes == 60_000
    assert p.merge == "mean"
    assert p.exploration == "constant"  # ours: the paper states no exploration schedule


def test_toolbox_registers_the_two_mutations_apart():
    tb = make_toolbox("CartPole-v0", "q", preset="paper")
    assert "learner" not in tb.mutate.keywords  # the tree only
    assert tb.mutate_learned.keywords == {"learner": tb.settings.learner, "indpb": 0.1}


def test_evolve_passes_the_presets_learned_mutpb(monkeypatch):
    import evorl_deap.evolution.toolbox as module

    seen = {}

    def fake_ea_evorl(population, toolbox, cxpb, mutpb, ngen, **kwargs):
        seen.update(kwargs, cxpb=cxpb, mutpb=mutpb)
        return population, None

    monkeypatch.setattr(module, "ea_evorl", fake_ea_evorl)
    tb = make_toolbox("CartPole-v0", "q", population_size=2, learned_mutpb=0.35)
    evolve(tb, ngen=1, verbose=False)
    assert (seen["cxpb"], seen["mutpb"], seen["learned_mutpb"]) == (0.5, 0.15, 0.35)


def test_the_paper_preset_is_the_default():
    assert make_toolbox("CartPole-v0", "q").settings.params == PRESETS["paper"]


def test_lineage_preset_adds_our_changes():
    tb = make_toolbox("CartPole-v0", "q", preset="lineage")
    assert tb.settings.params.exploration == "age"
    assert tb.settings.params.merge == "visits"
    assert tb.settings.learner.epsilon_schedule == "age"
    assert tb.mate.keywords["merge"] == "visits"


def test_the_renamed_preset_is_refused_with_its_new_name():
    with pytest.raises(ValueError, match="the preset 'default' is now called 'lineage'"):
        make_toolbox("CartPole-v0", "q", preset="default")


def test_paper_preset_learner_explores_constantly():
    tb = make_toolbox("CartPole-v0", "q", preset="paper")
    assert tb.settings.learner.epsilon_schedule == "constant"
    assert tb.mate.keywords["merge"] == "mean"


def test_visit_merge_only_for_q_tables():
    tb = make_toolbox("CartPole-v0", "dqn")
    assert isinstance(tb.settings.learner, DQNLearner)
    assert tb.mate.keywords["merge"] == "mean"


def test_ea_only_trees_have_no_learn_node():
    tb = make_toolbox("CartPole-v0", None)
    assert "learn" not in tb.pset.bt_spec.nodes
    assert tb.settings.method == "ea"


def test_overrides_and_methods():
    tb = make_toolbox("Acrobot-v1", QLearner(), population_size=4, exploration="constant")
    assert tb.settings.params.population_size == 4
    assert tb.settings.method == "eq"
    assert len(tb.population(n=4)) == 4


def test_evolve_runs_and_returns_hall_of_fame():
    tb = make_toolbox("CartPole-v0", "q", seed=1, population_size=4, infancy_episodes=1,
                      eval_episodes=2)
    pop, log, hof = evolve(tb, ngen=1, verbose=False)
    assert len(pop) == 4 and len(hof) == 1 and log.select("episodes") == [4, 8]


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(preset="fast"), ValueError, "preset"),
        (dict(learner="sarsa"), ValueError, "learner"),
        (dict(rewardless=-0.1), ValueError, "rewardless"),
        (dict(popsize=3), TypeError, "popsize"),
    ],
)
def test_bad_input(kwargs, exc, match):
    args = dict(learner="q")
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        make_toolbox("CartPole-v0", **args)


def test_evolve_is_reproducible_including_the_initial_trees():
    runs = []
    for _ in range(2):
        tb = make_toolbox("CartPole-v0", None, seed=4, population_size=4, eval_episodes=2)
        pop, log, _ = evolve(tb, ngen=1, verbose=False)
        runs.append(([str(ind) for ind in pop], log))
    assert runs[0] == runs[1]


def test_variation_respects_the_presets_size_limits():
    import random

    from evorl_deap.bt import tree_height

    tb = make_toolbox("CartPole-v0", None, seed=0, max_height=4, max_size=9)
    random.seed(0)
    pop = tb.population(n=20)
    for _ in range(30):
        for i in range(0, len(pop) - 1, 2):
            tb.mate(pop[i], pop[i + 1])
        for ind in pop:
            tb.mutate(ind)
            assert len(ind) <= 9 and tree_height(ind) <= 4


class _CountingEvaluate:
    """A user's own evaluation: counts calls and scores every tree by its size."""

    def __init__(self):
        self.calls = 0

    def __call__(self, individual, seed=None):
        self.calls += 1
        individual.learned = None
        individual.stats = {"instinct_ratio": 0.0}
        return (float(len(individual)),)


def test_a_re_registered_evaluate_is_used_instead_of_the_batched_one():
    toolbox = make_toolbox("CartPole-v0", learner="q", seed=0, population_size=4,
                           infancy_episodes=1, eval_episodes=2)
    try:
        assert hasattr(toolbox, "evaluate_population")
        mine = _CountingEvaluate()
        toolbox.register("evaluate", mine)
        with pytest.warns(UserWarning, match="registered again"):
            pop, log, _ = evolve(toolbox, ngen=1)
        assert mine.calls == 8  # 4 individuals x 2 generations (0 and 1)
        assert all(ind.fitness.values[0] == len(ind) for ind in pop)
    finally:
        toolbox.close()


def test_users_own_creator_classes_are_left_alone():
    # a user's 2-objective FitnessMax and their own Agent, made before make_toolbox
    if not hasattr(creator, "FitnessMax"):
        creator.create("FitnessMax", base.Fitness, weights=(1.0, 1.0))
    if not hasattr(creator, "Agent"):
        creator.create("Agent", list, fitness=creator.FitnessMax)
    before = (creator.FitnessMax, creator.FitnessMax.weights, creator.Agent)
    tb = make_toolbox("CartPole-v0", seed=1, population_size=4, infancy_episodes=1,
                      eval_episodes=2)
    pop, log, hof = evolve(tb, ngen=1, verbose=False)
    tb.close()
    assert (creator.FitnessMax, creator.FitnessMax.weights, creator.Agent) == before
    assert all(type(ind) is EvoRLIndividual for ind in pop)
    assert all(type(ind.fitness) is EvoRLFitness and ind.fitness.weights == (1.0,)
               for ind in pop)


def test_individuals_pickle_and_clone_with_their_state():
    tb = make_toolbox("CartPole-v0", seed=1, population_size=2, infancy_episodes=1,
                      eval_episodes=2)
    pop, _, _ = evolve(tb, ngen=0, verbose=False)
    tb.close()
    for copy in (pickle.loads(pickle.dumps(pop[0])), tb.clone(pop[0])):
        assert type(copy) is EvoRLIndividual and str(copy) == str(pop[0])
        assert copy.fitness.values == pop[0].fitness.values
        assert copy.stats == pop[0].stats
        np.testing.assert_array_equal(copy.learned["q"], pop[0].learned["q"])


def test_env_kwargs_reach_every_evaluation():
    toolbox = make_toolbox("FrozenLake-v1", "q", seed=0, population_size=4, infancy_episodes=1,
                           eval_episodes=2, env_kwargs={"is_slippery": False,
                                                        "max_episode_steps": 9})
    assert toolbox.settings.env_kwargs == {"is_slippery": False, "max_episode_steps": 9}
    assert toolbox.evaluate.keywords["env_kwargs"] == toolbox.settings.env_kwargs
    pop, logbook, _ = evolve(toolbox, ngen=1, verbose=False)
    # At most 9 steps per maturity episode, 2 episodes per individual.
    assert all(ind.stats["eval_steps"] <= 18 for ind in pop)


def test_an_env_without_time_limit_gets_the_default_cap():
    toolbox = make_toolbox("CliffWalking-v1", "q", seed=0)
    assert toolbox.settings.env_kwargs == {"max_episode_steps": 1000}


def test_learner_kwargs_and_unknown_fields():
    toolbox = make_toolbox("FrozenLake-v1", "dqn", learner_kwargs={"hidden": [8, 8]})
    assert toolbox.settings.learner.hidden == (8, 8)
    with pytest.raises(TypeError, match=r"unknown QLearner field\(s\) \['hidden'\]"):
        make_toolbox("FrozenLake-v1", "q", learner_kwargs={"hidden": [8]})
    with pytest.raises(ValueError, match="need a learner"):
        make_toolbox("FrozenLake-v1", None, learner_kwargs={"gamma": 0.9})


def test_oversized_q_table_is_refused_before_any_evaluation():
    pytest.importorskip("Box2D", reason="LunarLander-v3 needs Box2D (the box2d extra)")
    with pytest.raises(ValueError, match=r"100,000,000 cells.*bins=.*DQN or PPO"):
        make_toolbox("LunarLander-v3", "q", bins=10)
    toolbox = make_toolbox("LunarLander-v3", "q")
    assert toolbox.evaluate.keywords["bins"] is None  # the capped default: 4 per dimension


def test_ea_only_is_the_same_under_every_preset():
    """The presets differ only in how a learner explores and merges, so an EA-only run (no
    learner) is the same under each: the report lets one preset's EA-only cell serve them all."""
    runs = []
    for preset in sorted(PRESETS):
        tb = make_toolbox("CartPole-v0", None, 0.0, seed=3, preset=preset, population_size=8,
                          eval_episodes=5)
        pop, log, _ = evolve(tb, ngen=3, verbose=False)
        runs.append(([str(ind) for ind in pop], log.chapters["fitness"].select("max")))
    assert len(runs) >= 2 and all(run == runs[0] for run in runs)
