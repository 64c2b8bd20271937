"""ePPO on CartPole-v0 with 30% rewardless states, and the evolved agent played back.

The best agent's policy asks its behaviour tree first and the greedy PPO actor wherever the
tree is silent, exactly as in the fitness evaluation; here it is rebuilt from the run's plain
files (tree text and an ``.npz`` of weights) and plays fresh episodes.

    python examples/eppo_cartpole.py [--quick] [--out runs/eppo_cartpole]
"""

from __future__ import annotations

import argparse

from evorl_deap.experiments import RunConfig, load_policy, run_one


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a tiny run (seconds)")
    ap.add_argument("--out", default="runs/eppo_cartpole", help="run folder (replaced)")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)

    if args.quick:
        config = RunConfig(method="eppo", budget=8, population_size=4, infancy_episodes=1,
                           eval_episodes=2)
    else:
        config = RunConfig(method="eppo", budget=9000)
    summary = run_one(config, args.out, force=True, workers=1 if args.quick else args.workers)
    print(f"final best {summary['final_best']:.1f}; best instinct {summary['best_tree']}")

    policy = load_policy(args.out)
    played = policy.rollout(episodes=5, seed=123)
    print(f"5 fresh episodes: {played['returns']}, instinct ratio "
          f"{played['instinct_ratio']:.2f}")


if __name__ == "__main__":
    main()
