"""Evo-RL on CartPole-v0 with 30% rewardless states: evolved instinct + tabular Q-learning.

The paper's eQ setting with its preset (the library's default; ``--preset lineage`` adds our
exploration by lineage age and the visit-weighted Q merge). Each
generation every agent lives a whole life: 10 infancy episodes of Q-learning on the rewardless
environment wherever its behaviour tree is silent, then 100 greedy episodes on the true reward
that make its fitness. One line per generation; a few minutes on 2 cores.

    python examples/evorl_cartpole.py [--quick] [--workers 2] [--preset lineage] [--seed 0]
"""

from __future__ import annotations

import argparse

from evorl_deap import evolve, make_toolbox, render


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a tiny run (seconds)")
    ap.add_argument("--generations", type=int, default=40)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--preset", choices=["lineage", "paper"], default="paper")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    overrides = {}
    ngen = args.generations
    if args.quick:
        overrides = dict(population_size=6, infancy_episodes=2, eval_episodes=5)
        ngen = 2
    toolbox = make_toolbox("CartPole-v0", learner="q", rewardless=0.3, seed=args.seed,
                           preset=args.preset, workers=args.workers, **overrides)
    try:
        pop, logbook, hof = evolve(toolbox, ngen=ngen, verbose=True)
    finally:
        toolbox.close()
    best = hof[0]
    episodes = logbook.select("episodes")[-1]
    print(f"\nbest agent after {episodes} training episodes: fitness "
          f"{best.fitness.values[0]:.1f}, instinct decides "
          f"{best.stats['instinct_ratio']:.0%} of its steps")
    print(render(best, toolbox.pset))


if __name__ == "__main__":
    main()
