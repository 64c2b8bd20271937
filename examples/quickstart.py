"""Quickstart: the default ``evorl-deap run`` from Python, then its report and its agent.

eQ-learning on CartPole-v0 with 30% rewardless states (the paper's preset, the library's
default), for the paper's budget of 60,000 training episodes: about 2 minutes on 2 cores. The
run folder gets the config, the logbook, the best agent and a report with tables and figures;
the agent then loads back into a policy and plays a few episodes.

    python examples/quickstart.py [--quick] [--out runs/quickstart] [--workers 2]
"""

from __future__ import annotations

import argparse

from evorl_deap.experiments import RunConfig, load_policy, run_one, write_report


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a tiny run (seconds)")
    ap.add_argument("--out", default="runs/quickstart", help="run folder (replaced)")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)

    config = RunConfig()  # eq, CartPole-v0, 30% rewardless, seed 0, the default budget
    if args.quick:
        config = RunConfig(budget=36, population_size=6, infancy_episodes=2, eval_episodes=5)
    summary = run_one(config, args.out, force=True, workers=args.workers)
    print(f"final best {summary['final_best']:.1f} after {summary['episodes']:,} episodes; "
          f"best instinct: {summary['best_tree']}")
    written = write_report([args.out], f"{args.out}/report")
    print(f"report: {written['report.md']}")

    policy = load_policy(args.out)
    played = policy.rollout(episodes=3, seed=100)
    print(f"3 fresh episodes: {played['returns']} "
          f"(instinct decided {played['instinct_ratio']:.0%} of the steps)")


if __name__ == "__main__":
    main()
