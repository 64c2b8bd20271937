"""Compose Evo-RL yourself: DEAP's ``creator``, ``base.Toolbox`` and ``tools``, our pieces,
and a loop you write.

Our pieces are a behaviour-tree primitive set (``make_pset``, ``gen_bt``), the Evo-RL fitness
(``evaluate``: infancy with a Q-learner where the tree is silent, then greedy maturity), and the
inheriting variation (``mate`` averages the parents' Q-tables into the children, ``mutate``
changes the tree, ``mut_learned`` perturbs the learned state, each with its own probability as
in the paper: 15% and 20%). The loop below is ``eaSimple``'s shape, with two differences: the
learned-state mutation is a step of its own, and every offspring is re-evaluated, since each
one is newborn and must learn.

    python examples/compose_your_own_toolbox.py [--quick]
"""

from __future__ import annotations

import argparse
import random

import numpy as np
from deap import base, creator, gp, tools

from evorl_deap import (
    QLearner,
    evaluate,
    gen_bt,
    make_env,
    make_pset,
    mate,
    mut_learned,
    mutate,
    render,
)

ENV_ID = "CartPole-v0"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a tiny run (seconds)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    pop_size, ngen, infancy, maturity = (6, 2, 2, 5) if args.quick else (30, 30, 10, 100)
    random.seed(args.seed)

    env = make_env(ENV_ID)
    pset = make_pset(env)  # sequence/selector/invert, le/gt conditions, a0/a1, learn
    env.close()
    learner = QLearner()

    if not hasattr(creator, "FitnessMax"):
        creator.create("FitnessMax", base.Fitness, weights=(1.0,))
    if not hasattr(creator, "Agent"):
        creator.create("Agent", gp.PrimitiveTree, fitness=creator.FitnessMax, learned=None,
                       stats=None)
    toolbox = base.Toolbox()
    toolbox.register("expr", gen_bt, pset=pset, min_=1, max_=3)
    toolbox.register("individual", tools.initIterate, creator.Agent, toolbox.expr)
    toolbox.register("population", tools.initRepeat, list, toolbox.individual)
    toolbox.register("evaluate", evaluate, pset=pset, env_id=ENV_ID, learner=learner,
                     rewardless=0.3, infancy_episodes=infancy, eval_episodes=maturity,
                     mask_seed=args.seed)
    toolbox.register("select", tools.selTournament, tournsize=3)
    toolbox.register("mate", mate, learner=learner)
    toolbox.register("mutate", mutate, pset=pset)  # the tree only
    toolbox.register("mutate_learned", mut_learned, learner=learner, indpb=0.1)

    stats = tools.Statistics(lambda ind: ind.fitness.values[0])
    stats.register("avg", np.mean)
    stats.register("max", np.max)
    logbook = tools.Logbook()
    hof = tools.HallOfFame(1)

    pop = toolbox.population(n=pop_size)
    for gen in range(ngen + 1):
        if gen > 0:
            pop = [toolbox.clone(ind) for ind in toolbox.select(pop, len(pop))]
            for a, b in zip(pop[::2], pop[1::2]):
                if random.random() < 0.5:
                    toolbox.mate(a, b)
            for ind in pop:
                if random.random() < 0.15:
                    toolbox.mutate(ind)
                if random.random() < 0.2:  # independent of the tree's mutation
                    toolbox.mutate_learned(ind)
        # evaluate() also sets ind.learned and ind.stats; the builtin map keeps them (a
        # process pool would not: see ea_evorl, which carries them back explicitly).
        for i, ind in enumerate(pop):
            ind.fitness.values = toolbox.evaluate(ind, seed=1000 * gen + i)
        hof.update(pop)
        logbook.record(gen=gen, **stats.compile(pop))
        print(logbook.stream)

    best = hof[0]
    print(f"\nbest fitness {best.fitness.values[0]:.1f}; instinct decides "
          f"{best.stats['instinct_ratio']:.0%} of its steps:")
    print(render(best, pset))


if __name__ == "__main__":
    main()
