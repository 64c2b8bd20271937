"""Quickstart: evolve an instinct-only behaviour tree for CartPole-v1 with plain DEAP.

The pset comes from ``make_pset``; everything else is the textbook DEAP loop
(``algorithms.eaSimple``). Fitness is the mean return of 10 episodes of the instinct alone;
where the tree is silent (or says ``learn``, with no learner here) the pset's documented
default action is taken.

Usage: ``python examples/quickstart_instinct.py [--quick] [--seed N]``
"""

from __future__ import annotations

import argparse
import random

import gymnasium as gym
import numpy as np
from deap import algorithms, base, creator, gp, tools

from evorl_deap.bt import compile_bt, cx_bt, gen_bt, make_pset, mut_bt, render


def episode_returns(tree, pset, env, episodes: int, seed: int) -> float:
    """Mean return of ``episodes`` episodes of the instinct alone."""
    instinct = compile_bt(tree, pset)
    default = pset.bt_spec.default_action
    total = 0.0
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        done = False
        while not done:
            action = instinct(obs)
            obs, reward, terminated, truncated, _ = env.step(default if action is None
                                                             else action)
            total += float(reward)
            done = terminated or truncated
    return total / episodes


def evaluate(individual, pset, env, episodes: int, seed: int) -> tuple[float]:
    return (episode_returns(individual, pset, env, episodes, seed),)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller population, fewer gens")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    pop_size, ngen = (100, 12) if args.quick else (200, 25)

    random.seed(args.seed)
    np.random.seed(args.seed)
    env = gym.make("CartPole-v1")
    pset = make_pset(env)

    if not hasattr(creator, "Instinct"):
        creator.create("FitnessMax", base.Fitness, weights=(1.0,))
        creator.create("Instinct", gp.PrimitiveTree, fitness=creator.FitnessMax)
    toolbox = base.Toolbox()
    toolbox.register("expr", gen_bt, pset=pset, min_=2, max_=5)
    toolbox.register("individual", tools.initIterate, creator.Instinct, toolbox.expr)
    toolbox.register("population", tools.initRepeat, list, toolbox.individual)
    toolbox.register("evaluate", evaluate, pset=pset, env=env, episodes=10, seed=args.seed)
    toolbox.register("select", tools.selTournament, tournsize=3)
    toolbox.register("mate", cx_bt, max_height=8)
    toolbox.register("mutate", mut_bt, pset=pset, max_height=8)

    pop = toolbox.population(n=pop_size)
    hof = tools.HallOfFame(1)
    stats = tools.Statistics(lambda ind: ind.fitness.values[0])
    stats.register("mean", np.mean)
    stats.register("max", np.max)
    algorithms.eaSimple(pop, toolbox, cxpb=0.5, mutpb=0.3, ngen=ngen, stats=stats,
                        halloffame=hof, verbose=True)
    best = hof[0]
    print("\nbest instinct:", str(best))
    print(render(best, pset))
    score = episode_returns(best, pset, env, 10, args.seed + 1000)
    print(f"score: {best.fitness.values[0]:.1f} (training episodes), "
          f"{score:.1f} (10 fresh episodes)")


if __name__ == "__main__":
    main()
