"""eDQN and ePPO within an infancy: gradient steps per infancy, and what inheritance buys.

Each run is ``make_toolbox(env, learner, rewardless, seed, preset="paper")`` and ``evolve``
with a training-episode ``budget``: the paper's evolutionary settings and the learners'
default RL settings (ours; the paper gives none, see ``docs/rl-settings.rst``). Per generation
it records, from every individual's infancy statistics, the gradient steps its learner took
(min and mean over the population; the min over the individuals whose learner acted at all,
and how many never acted because their instinct claimed every step) and the best fitness.
Every seed runs twice: with the paper's Lamarckian inheritance and with ``inheritance=
"baldwinian"`` (every infancy starts from fresh weights, buffer and optimizer), so the
difference is what the learned state passed on buys.

    python benchmarks/deep_infancy.py            # 3 seeds, 0% and 30% rewardless, 1,200 episodes
    python benchmarks/deep_infancy.py --quick    # tiny sizes (under a minute); figures mean little
    python benchmarks/deep_infancy.py --learners dqn --rewardless 0.3 --seeds 0 1 2 3 4 \\
        --budget 4200 --stop-when-solved --no-baseline   # one cell of the issue's targets

``--stop-when-solved`` ends a run after the first generation whose best individual is solved,
as the paper's protocol does; ``solved_at`` is the training episodes spent up to and including
that generation. The last line printed is one JSON object with every run.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from evorl_deap import DQNLearner, PPOLearner, evolve, make_toolbox  # noqa: E402

ENV_ID = "CartPole-v0"
LEARNERS = {"dqn": DQNLearner, "ppo": PPOLearner}
QUICK = dict(population_size=6, eval_episodes=10)


def infancy_figures(population) -> dict:
    """Gradient steps of one generation's infancies."""
    grads = np.array([ind.stats.get("grad_steps", 0) for ind in population])
    acted = np.array([ind.stats.get("learner_transitions", 0) > 0 for ind in population])
    return {
        "grad_min": int(grads.min()),
        "grad_mean": round(float(grads.mean()), 1),
        "grad_min_acting": int(grads[acted].min()) if acted.any() else None,
        "never_acting": int((~acted).sum()),
        "transitions_mean": round(float(np.mean([ind.stats.get("learner_transitions", 0)
                                                 for ind in population])), 1),
    }


def one_run(learner: str, rewardless: float, seed: int, budget: int, inheritance: str,
            stop_when_solved: bool, sizes: dict, env_id: str = ENV_ID,
            options: dict | None = None) -> dict:
    """One seeded Evo-RL run; per-generation infancy figures and best fitness.

    :param options: learner settings other than the defaults, e.g. ``{"inherit_buffer": 2000}``.
    """
    config = LEARNERS[learner](**(options or {}))
    toolbox = make_toolbox(env_id, config, rewardless, seed, preset="paper", **sizes)
    gens: list[dict] = []
    spent = [0]

    def on_generation(gen, population, logbook):
        spent[0] = int(logbook[-1]["episodes"])
        row = infancy_figures(population)
        row.update(gen=gen, episodes=spent[0],
                   best=round(max(ind.fitness.values[0] for ind in population), 2),
                   solved=any(ind.stats.get("solved", False) for ind in population))
        gens.append(row)

    t0 = time.perf_counter()
    try:
        evolve(toolbox, budget=budget, verbose=False, inheritance=inheritance,
               stop_when_solved=stop_when_solved, on_generation=on_generation)
    finally:
        toolbox.close()
    solved = [g["episodes"] for g in gens if g["solved"]]
    later = [g for g in gens if g["gen"] > 0]
    return {
        "learner": learner, "rewardless": rewardless, "seed": seed, "budget": budget,
        "inheritance": inheritance, "env": env_id, "options": options or {},
        "final_best": gens[-1]["best"],
        "solved_at": solved[0] if solved else None,
        "episodes": spent[0],
        "generations": len(gens),
        "grad_min_after_gen0": min((g["grad_min"] for g in later), default=None),
        "grad_min_acting_after_gen0": min((g["grad_min_acting"] for g in later
                                           if g["grad_min_acting"] is not None), default=None),
        "seconds": round(time.perf_counter() - t0, 1),
        "per_generation": gens,
    }


def summary(runs: list[dict]) -> dict:
    """Mean final best per (learner, rewardless, inheritance) over its seeds."""
    out: dict = {}
    for r in runs:
        key = f"{r['learner']}/{r['rewardless']:g}/{r['inheritance']}"
        out.setdefault(key, []).append(r["final_best"])
    return {k: {"mean_final_best": round(float(np.mean(v)), 2), "runs": len(v),
                "final_best": v} for k, v in out.items()}


def measure(quick: bool = False, learners=("dqn", "ppo"), rewardless=None, seeds=None,
            budget=None, baseline: bool = True, stop_when_solved: bool = False,
            env_id: str = ENV_ID, verbose: bool = True, options: dict | None = None,
            only_baseline: bool = False) -> dict:
    """Every run of the benchmark and their summary (see the module docstring)."""
    warnings.filterwarnings("ignore")
    rewardless = rewardless or ((0.3,) if quick else (0.0, 0.3))
    seeds = seeds or ((0,) if quick else (0, 1, 2))
    budget = budget or (2 * QUICK["population_size"] * 10 if quick else 1200)
    sizes = QUICK if quick else {}
    modes = ("baldwinian",) if only_baseline else \
        ("lamarckian", "baldwinian") if baseline else ("lamarckian",)
    runs = []
    for learner in learners:
        for frac in rewardless:
            for seed in seeds:
                for mode in modes:
                    r = one_run(learner, frac, seed, budget, mode, stop_when_solved, sizes,
                                env_id, options)
                    runs.append(r)
                    if verbose:
                        print(f"{learner:4s} {frac:4.0%} seed {seed} {mode:10s} final best "
                              f"{r['final_best']:7.2f} solved@{r['solved_at']} after "
                              f"{r['episodes']} episodes; min grad steps after gen 0 "
                              f"{r['grad_min_after_gen0']} (acting learners: "
                              f"{r['grad_min_acting_after_gen0']}); {r['seconds']} s",
                              flush=True)
    return {"benchmark": "deep_infancy", "mode": "quick" if quick else "full", "env": env_id,
            "preset": "paper", "sizes": sizes or "paper", "budget": budget,
            "stop_when_solved": stop_when_solved, "options": options or {},
            "summary": summary(runs), "runs": runs}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes (under a minute)")
    ap.add_argument("--learners", nargs="+", default=["dqn", "ppo"], choices=["dqn", "ppo"])
    ap.add_argument("--rewardless", nargs="+", type=float, default=None,
                    help="shares of rewardless states (default 0 and 0.3)")
    ap.add_argument("--seeds", nargs="+", type=int, default=None, help="run seeds (0 1 2)")
    ap.add_argument("--budget", type=int, default=None, help="training episodes (1,200)")
    ap.add_argument("--env", default=ENV_ID, help=f"gymnasium id (default {ENV_ID})")
    ap.add_argument("--stop-when-solved", action="store_true",
                    help="end a run at its first solved generation (the paper's protocol)")
    ap.add_argument("--no-baseline", action="store_true",
                    help="skip the runs without inheritance")
    ap.add_argument("--only-baseline", action="store_true",
                    help="only the runs without inheritance")
    ap.add_argument("--set", nargs="+", default=[], metavar="NAME=VALUE",
                    help="learner settings, e.g. inherit_buffer=2000 (values read as JSON)")
    args = ap.parse_args(argv)
    options = {}
    for item in args.set:
        name, sep, value = item.partition("=")
        if not sep:
            ap.error(f"--set takes NAME=VALUE; got {item!r}")
        try:
            options[name] = json.loads(value)
        except json.JSONDecodeError:
            ap.error(f"--set {name}: {value!r} is not a JSON value (true, 2000, 0.5, ...)")
    figures = measure(args.quick, tuple(args.learners),
                      tuple(args.rewardless) if args.rewardless else None,
                      tuple(args.seeds) if args.seeds else None, args.budget,
                      not args.no_baseline, args.stop_when_solved, args.env,
                      options=options, only_baseline=args.only_baseline)
    for key, s in figures["summary"].items():
        print(f"{key:28s} mean final best {s['mean_final_best']:7.2f} over {s['runs']} runs")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
