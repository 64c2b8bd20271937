"""Quickstart: evolve an instinct-only behaviour tree for CartPole-v1 with plain DEAP.

The pset comes from ``make_pset``; everything else is the textbook DEAP loop
(``algorithms.eaSimple``). Fitness is the mean return of 10 episodes of the instinct alone,
played side by side in gymnasium's numpy ``CartPoleVectorEnv`` and decided by the compiled
tree's batched tick (``Instinct.batch``). There is no learner, so the set has no ``learn``
node, and where the tree is silent the pset's documented default action is taken.

Usage: ``python examples/quickstart_instinct.py [--quick] [--seed N]``
"""

from __future__ import annotations

import argparse
import random

import gymnasium as gym
import numpy as np
from deap import algorithms, base, creator, gp, tools

from evorl_deap.bt import compile_bt, cx_bt, gen_bt, make_pset, mut_bt, render

EPISODES = 10


def episode_returns(tree, pset, env, seed: int) -> float:
    """Mean return of one episode in each of ``env``'s sub-environments, instinct alone."""
    instinct = compile_bt(tree, pset)
    default = pset.bt_spec.default_action
    obs, _ = env.reset(seed=seed)
    alive = np.ones(env.num_envs, dtype=bool)
    total = np.zeros(env.num_envs)
    while alive.any():
        actions, claimed = instinct.batch(obs)
        obs, reward, terminated, truncated, _ = env.step(np.where(claimed, actions, default))
        # The vector env resets a finished episode on the next step: count live ones only.
        total += np.where(alive, reward, 0.0)
        alive &= ~(terminated | truncated)
    return float(total.mean())


def evaluate(individual, pset, env, seed: int, cache: dict) -> tuple[float]:
    """Fitness of one tree; ``cache`` holds the returns of trees already seen (by text):
    variation often gives back a parent's tree, and an evaluation is deterministic."""
    text = str(individual)
    if text not in cache:
        cache[text] = episode_returns(individual, pset, env, seed)
    return (cache[text],)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller population, fewer gens")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    pop_size, ngen = (100, 12) if args.quick else (200, 25)

    random.seed(args.seed)
    np.random.seed(args.seed)
    env = gym.make_vec("CartPole-v1", num_envs=EPISODES, vectorization_mode="vector_entry_point")
    # The id brings CartPole's velocity ranges; no learner here, so no ``learn`` node.
    pset = make_pset(gym.make("CartPole-v1"), nodes=("sequence", "selector", "invert", "le", "gt"))

    if not hasattr(creator, "Instinct"):
        creator.create("FitnessMax", base.Fitness, weights=(1.0,))
        creator.create("Instinct", gp.PrimitiveTree, fitness=creator.FitnessMax)
    toolbox = base.Toolbox()
    toolbox.register("expr", gen_bt, pset=pset, min_=2, max_=4)
    toolbox.register("individual", tools.initIterate, creator.Instinct, toolbox.expr)
    toolbox.register("population", tools.initRepeat, list, toolbox.individual)
    toolbox.register("evaluate", evaluate, pset=pset, env=env, seed=args.seed, cache={})
    toolbox.register("select", tools.selTournament, tournsize=3)
    toolbox.register("mate", cx_bt, max_height=8)
    toolbox.register("mutate", mut_bt, pset=pset, max_height=8)

    pop = toolbox.population(n=pop_size)
    hof = tools.HallOfFame(1)
    stats = tools.Statistics(lambda ind: ind.fitness.values[0])
    stats.register("mean", np.mean)
    stats.register("max", np.max)
    algorithms.eaSimple(pop, toolbox, cxpb=0.5, mutpb=0.5, ngen=ngen, stats=stats,
                        halloffame=hof, verbose=True)
    best = hof[0]
    print("\nbest instinct:", str(best))
    print(render(best, pset))
    score = episode_returns(best, pset, env, args.seed + 1000)
    print(f"score: {best.fitness.values[0]:.1f} (training episodes), "
          f"{score:.1f} ({EPISODES} fresh episodes)")


if __name__ == "__main__":
    main()
