"""One Evo-RL generation (eQ, or ePPO) on CartPole-v0, against a straightforward reference.

The reference, written out below, is what a first implementation does: one ``gym.make`` env
stepped per step, the scalar instinct tick and the scalar learner, for the infancy and for
every maturity episode. Ours is ``ea_evorl``'s evaluation of the same population with the same
seeds (infancy per step, maturity batched over the evaluation episodes), on 1 and 2 pool
workers. The agents carry competent instincts, so episodes run near CartPole-v0's 200-step
limit (the setting docs/design.rst's figures were measured in).

    python benchmarks/generation.py           # 30 individuals, 10 infancy + 100 maturity
    python benchmarks/generation.py --quick   # 10 individuals (under a minute)
    python benchmarks/generation.py --learner ppo   # ePPO instead of eQ

Last line: one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from functools import partial

import gymnasium as gym
import numpy as np
from deap import gp

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from evorl_deap import PPOLearner, QLearner, RewardlessStates, compile_bt, make_pset  # noqa: E402
from evorl_deap.evolution import evaluate_generation  # noqa: E402
from evorl_deap.evolution.evaluate import evaluate, evaluate_population  # noqa: E402
from evorl_deap.evolution.parallel import ProcessMap  # noqa: E402
from evorl_deap.evolution.seeding import derive_seed  # noqa: E402
from evorl_deap.evolution.toolbox import EvoRLIndividual  # noqa: E402

ENV_ID = "CartPole-v0"
TREES = (
    "selector(sequence(gt(x3, 0.0), a1), a0)",
    "selector(sequence(gt(x3, 0.3), a1), selector(sequence(le(x3, -0.3), a0), learn))",
    "selector(sequence(gt(x2, 0.0), a1), a0)",
)
#: ``--learner`` choices.
LEARNERS = {"q": QLearner, "ppo": PPOLearner}


def reference_generation(population, pset, rewardless, infancy, maturity, seed,
                         env_id=ENV_ID, learner_config=None):
    """The straightforward loop: per step, one env, scalar tick, scalar learner.

    :param learner_config: any learner config (default ``QLearner()``).
    """
    config = QLearner() if learner_config is None else learner_config
    steps = 0
    fitnesses = []
    for i, ind in enumerate(population):
        s = derive_seed(seed, 0, i)
        instinct = compile_bt(ind, pset)
        env = RewardlessStates(gym.make(env_id), rewardless, seed=0)
        learner = config.build(env.observation_space, env.action_space, seed=s,
                               binning=env.binning, env_id=env_id)
        gamma = learner.config.gamma
        obs, _ = env.reset(seed=s)
        for _ in range(infancy):
            pending = None  # (obs, action, reward sum, discount, feedback)
            done = False
            while not done:
                action = instinct(obs)
                if action is None:
                    if pending is not None:
                        learner.observe(pending[0], pending[1], pending[2], obs, pending[3],
                                        False, pending[4])
                    action = learner.act(obs, explore=True)
                    pending = [obs, action, 0.0, 1.0, True]
                obs2, r, term, trunc, info = env.step(action)
                steps += 1
                if pending is not None:
                    pending[2] += pending[3] * r
                    pending[3] *= gamma
                    pending[4] = pending[4] and not info["rewardless"]
                done = term or trunc
                if done and pending is not None:
                    learner.observe(pending[0], pending[1], pending[2], obs2, pending[3], term,
                                    pending[4])
                obs = obs2
            learner.end_episode()
            obs, _ = env.reset()
        learner.finish()
        env.close()
        eval_env = gym.make(env_id)
        total = 0.0
        obs, _ = eval_env.reset(seed=s + 1)
        for _ in range(maturity):
            done = False
            while not done:
                action = instinct(obs)
                if action is None:
                    action = learner.act(obs, explore=False)
                obs, r, term, trunc, _ = eval_env.step(action)
                total += r
                steps += 1
                done = term or trunc
            obs, _ = eval_env.reset()
        eval_env.close()
        fitnesses.append(total / maturity)
    return steps, fitnesses


class _Toolbox:
    """The toolbox entries ``evaluate_generation`` uses: ``evaluate``, ``map`` and, for the
    population-batched path, ``evaluate_population``."""

    def __init__(self, evaluate_fn, map_fn=map, population_fn=None):
        self.evaluate = evaluate_fn
        self.map = map_fn
        if population_fn is not None:
            self.evaluate_population = population_fn


def make_population(pset, n):
    return [EvoRLIndividual(gp.PrimitiveTree.from_string(TREES[i % len(TREES)], pset))
            for i in range(n)]


def ours(population, evaluate_fn, seed, workers, population_fn=None):
    pmap = ProcessMap(workers) if workers > 1 else None
    try:
        tb = _Toolbox(evaluate_fn, pmap if pmap is not None else map, population_fn)
        t0 = time.perf_counter()
        _, train_steps, eval_steps = evaluate_generation(population, tb, 0, seed)
        return time.perf_counter() - t0, train_steps + eval_steps
    finally:
        if pmap is not None:
            pmap.close()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10 individuals (under a minute)")
    ap.add_argument("--population", type=int, default=None)
    ap.add_argument("--rewardless", type=float, default=0.3)
    ap.add_argument("--learner", choices=sorted(LEARNERS), default="q",
                    help="the learner of every individual (default: q)")
    args = ap.parse_args(argv)
    config = LEARNERS[args.learner]()
    n = args.population or (10 if args.quick else 30)
    infancy, maturity = 10, 100
    seed = 1
    pset = make_pset(gym.make(ENV_ID))
    evaluate_fn = partial(evaluate, pset=pset, env_id=ENV_ID, learner=config,
                          rewardless=args.rewardless, infancy_episodes=infancy,
                          eval_episodes=maturity, mask_seed=0)

    t0 = time.perf_counter()
    ref_steps, ref_fit = reference_generation(make_population(pset, n), pset, args.rewardless,
                                              infancy, maturity, seed,
                                              learner_config=config)
    ref_time = time.perf_counter() - t0

    settings = dict(pset=pset, env_id=ENV_ID, learner=config, rewardless=args.rewardless,
                    infancy_episodes=infancy, eval_episodes=maturity, mask_seed=0)
    population_fn = partial(evaluate_population, **settings)
    rows = [("reference (per step, scalar)", ref_time, ref_steps)]
    results = {}
    for mode, fn in (("per-individual", None), ("batched", population_fn)):
        for workers in (1, 2):
            pop = make_population(pset, n)
            wall, steps = ours(pop, evaluate_fn, seed, workers, fn)
            results[mode, workers] = (wall, [ind.fitness.values[0] for ind in pop])
            rows.append((f"ours, {mode}, {workers} worker(s)", wall, steps))

    print(f"One e{args.learner.upper()} generation on {ENV_ID}: {n} individuals, {infancy} "
          f"infancy + {maturity} maturity episodes, {args.rewardless:.0%} rewardless")
    print(f"{'implementation':36s} {'seconds':>9s} {'env steps':>11s} {'steps/s':>11s}")
    for name, wall, steps in rows:
        print(f"{name:36s} {wall:9.2f} {steps:11d} {steps / wall:11.0f}")
    figures = {"benchmark": "generation", "env": ENV_ID, "learner": args.learner,
               "population": n,
               "reference_s": round(ref_time, 3),
               "mean_fitness_reference": round(float(np.mean(ref_fit)), 2)}
    for mode in ("per-individual", "batched"):
        key = mode.replace("-", "_")
        one, two = results[mode, 1][0], results[mode, 2][0]
        figures[f"{key}_1_worker_s"] = round(one, 3)
        figures[f"{key}_2_workers_s"] = round(two, 3)
        figures[f"{key}_speedup_vs_reference"] = round(ref_time / one, 2)
        figures[f"{key}_speedup_2_vs_1_workers"] = round(one / two, 2)
        figures[f"{key}_mean_fitness"] = round(float(np.mean(results[mode, 1][1])), 2)
        print(f"{mode}: {figures[f'{key}_speedup_vs_reference']}x the reference (target 5x); "
              f"2 workers vs 1: {figures[f'{key}_speedup_2_vs_1_workers']}x (target 1.7x)")
    figures["target_speedup_vs_reference"] = 5.0
    figures["target_speedup_2_workers"] = 1.7
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
