"""EA-only vs RL-only vs Evo-RL on one plot, at one budget of training episodes.

The paper's comparison on CartPole-v0 with 30% rewardless states: ``ea_only`` evolves trees
alone (one evaluation counts as one training episode), ``rl_only`` trains one Q-learner for the
whole budget, and Evo-RL (``make_toolbox`` + ``evolve``) splits the budget over generations
of newborn learners guided by evolved instincts. All three logbooks share the axis of training
episodes, so the curves plot together.

    python examples/baselines.py [--quick] [--budget 6000] [--plot baselines.png]
"""

from __future__ import annotations

import argparse

from matplotlib.figure import Figure

from evorl_deap import ea_only, evolve, make_toolbox, rl_only

ENV_ID, SHARE = "CartPole-v0", 0.3


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a tiny budget (seconds)")
    ap.add_argument("--budget", type=int, default=6000)
    ap.add_argument("--plot", default="baselines.png")
    args = ap.parse_args(argv)
    sizes = dict(population_size=30, infancy_episodes=10, eval_episodes=100)
    budget = args.budget
    if args.quick:
        sizes, budget = dict(population_size=4, infancy_episodes=2, eval_episodes=3), 24
    per_gen = sizes["population_size"] * sizes["infancy_episodes"]

    _, ea_log, _ = ea_only(ENV_ID, budget, seed=0, population_size=sizes["population_size"],
                           eval_episodes=sizes["eval_episodes"])
    _, rl_log = rl_only(ENV_ID, "q", budget, SHARE, seed=0, eval_every=per_gen,
                        eval_episodes=sizes["eval_episodes"], exploration="age")
    toolbox = make_toolbox(ENV_ID, "q", SHARE, seed=0, **sizes)
    _, evo_log, _ = evolve(toolbox, budget=budget, ngen=budget // per_gen - 1, verbose=False)
    toolbox.close()

    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.add_subplot()
    for label, log in (("EA-only", ea_log), ("RL-only (Q)", rl_log), ("Evo-RL (eQ)", evo_log)):
        x = log.select("episodes")
        y = log.chapters["fitness"].select("max")
        ax.plot(x, y, marker=".", label=label)
        print(f"{label:>12}: best {y[-1]:7.1f} after {x[-1]:,} training episodes")
    ax.axhline(195, color="red", linestyle="--", linewidth=1, label="threshold")
    ax.set_xlabel("training episodes")
    ax.set_ylabel("best return (true reward)")
    ax.set_title(f"{ENV_ID}, {SHARE:.0%} rewardless, one seed")
    ax.legend()
    fig.savefig(args.plot, dpi=110)
    print(f"plot: {args.plot}")


if __name__ == "__main__":
    main()
