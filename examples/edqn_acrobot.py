"""eDQN on Acrobot-v1 with 30% rewardless states: an evolved instinct plus DQN.

``make_toolbox`` composes the paper's eDQN (population 30, 10 infancy and 100 maturity episodes
per agent and generation); ``evolve`` runs it with a checkpoint, so Ctrl-C and a rerun with
``--resume`` continue where it stopped. Acrobot's reward threshold is -100.

    python examples/edqn_acrobot.py [--quick] [--generations 20] [--workers 2] [--resume]
"""

from __future__ import annotations

import argparse

from evorl_deap import evolve, make_toolbox, render


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a tiny run (seconds)")
    ap.add_argument("--generations", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--checkpoint", default="edqn_acrobot.ckpt")
    ap.add_argument("--resume", action="store_true")
    args = ap.parse_args(argv)

    sizes, ngen = {}, args.generations
    if args.quick:  # a few short episodes: Acrobot's own limit is 500 steps
        sizes, ngen = dict(population_size=4, infancy_episodes=1, eval_episodes=2,
                           env_kwargs={"max_episode_steps": 100}), 1
    toolbox = make_toolbox("Acrobot-v1", learner="dqn", rewardless=0.3, seed=0,
                           workers=1 if args.quick else args.workers, **sizes)
    try:
        pop, logbook, hof = evolve(toolbox, ngen=ngen, verbose=True,
                                   checkpoint=None if args.quick else args.checkpoint,
                                   resume=args.resume)
    finally:
        toolbox.close()
    best = hof[0]
    print(f"\nbest return {best.fitness.values[0]:.1f} (threshold -100), instinct ratio "
          f"{best.stats['instinct_ratio']:.2f}")
    print(render(best, toolbox.pset))


if __name__ == "__main__":
    main()
