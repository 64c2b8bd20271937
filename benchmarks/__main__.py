"""The performance suite: Evo-RL generations against the limits, measured side by side.

    python -m benchmarks           # the paper's sizes (30 individuals, 10 + 100 episodes)
    python -m benchmarks --quick   # smaller populations and shares (under a minute)

For each env and learner it runs one generation of a fixed population (competent instincts,
some with a ``learn`` branch, so episodes run long) through the batched evaluation
(:func:`~evorl_deap.evolution.evaluate_population`; the fastest of 3 identical seeded
runs) and reports env-steps/s, the ratio
to raw batched stepping of the same physics with random actions (the limit of this design on
this machine), the same ratio for the maturity alone, and the ratio to the straightforward
per-step reference loop of ``benchmarks/generation.py`` (run on a share of the population:
its cost per step does not depend on the population). Then: eDQN's training cost per env step
against Stable-Baselines3 DQN with the same network and training settings; the same eQ
generation on 1 and 2 pool workers and on a local Ray instance with 2 CPUs; the paper's full
eQ CartPole-v0 budget (200 generations of 30) extrapolated from the fastest of those measured
generations (competent agents, so episodes run near the limit: an upper bound); the peak
RSS of a 30-individual eDQN generation in a fresh process; and ``benchmarks/deep_infancy.py``
(eDQN and ePPO gradient steps per infancy, final best with and without inheritance); and
from ``benchmarks/physics.py``, the compiled Acrobot-v1 and MountainCar-v0 row physics'
rows/s against gymnasium's sync vector env and the kernels' first-call cost; and from
``benchmarks/startup.py``, a fresh process's import and ``--help`` against the same with
PyTorch imported.

The last line is one JSON object with every figure, the targets and whether each was met.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import warnings
from dataclasses import dataclass
from functools import partial

import gymnasium as gym
import numpy as np
from deap import gp

from benchmarks.deep_infancy import measure as deep_infancy
from benchmarks.generation import reference_generation
from benchmarks.physics import first_call_s, rows_per_s
from benchmarks.protocol import measure as protocol
from benchmarks.startup import measure as startup
from evorl_deap.bt import make_pset
from evorl_deap.envs.acrobot import AcrobotVectorEnv
from evorl_deap.envs.cartpole import CartPoleVectorEnv
from evorl_deap.envs.mountaincar import MountainCarVectorEnv
from evorl_deap.evolution import evaluate_generation
from evorl_deap.evolution.evaluate import Newborn, evaluate_population
from evorl_deap.evolution.parallel import ProcessMap, RayMap
from evorl_deap.evolution.seeding import derive_seed
from evorl_deap.evolution.toolbox import EvoRLIndividual
from evorl_deap.learners import DQNLearner, PPOLearner, QLearner

SEED = 1
REWARDLESS = 0.3
TARGETS = {
    "eq_generation_vs_reference": 20.0,
    "maturity_vs_raw": 0.5,
    "edqn_cost_vs_sb3": 0.2,
    "full_eq_budget_s": 120.0,
    "edqn_peak_rss_mib": 2048.0,
}
#: Competent instincts per env, some leaving part of the state space to the learner.
TREES = {
    "CartPole-v0": (
        "selector(sequence(gt(x3, 0.0), a1), a0)",
        "selector(sequence(gt(x3, 0.3), a1), selector(sequence(le(x3, -0.3), a0), learn))",
        "selector(sequence(gt(x2, 0.0), a1), a0)",
    ),
    "Acrobot-v1": (
        "selector(sequence(gt(x4, 0.0), a2), a0)",
        "selector(sequence(gt(x4, 0.5), a2), selector(sequence(le(x4, -0.5), a0), learn))",
    ),
    "MountainCar-v0": (
        "selector(sequence(gt(x1, 0.0), a2), a0)",
        "selector(sequence(gt(x1, 0.01), a2), selector(sequence(le(x1, -0.01), a0), learn))",
    ),
}
PHYSICS = {"CartPole-v0": CartPoleVectorEnv, "Acrobot-v1": AcrobotVectorEnv,
           "MountainCar-v0": MountainCarVectorEnv}


@dataclass(frozen=True)
class Case:
    env_id: str
    method: str
    learner: object
    population: int
    infancy: int
    maturity: int
    reference_share: int


def cases(quick: bool) -> list[Case]:
    # A reference share holds every kind of tree of the population (trees cycle).
    small = dict(population=10, infancy=4, maturity=20, reference_share=2)
    main = dict(population=10, infancy=10, maturity=100, reference_share=3) if quick else \
        dict(population=30, infancy=10, maturity=100, reference_share=6)
    other = small if quick else dict(population=30, infancy=10, maturity=100, reference_share=4)
    return [
        Case("CartPole-v0", "eq", QLearner(), **main),
        Case("Acrobot-v1", "eq", QLearner(), **other),
        Case("MountainCar-v0", "eq", QLearner(), **other),
        Case("CartPole-v0", "edqn", DQNLearner(), **other),
        Case("CartPole-v0", "eppo", PPOLearner(), **other),
    ]


def population(env_id: str, pset, n: int) -> list[Newborn]:
    trees = TREES[env_id]
    return [Newborn(gp.PrimitiveTree.from_string(trees[i % len(trees)], pset)) for i in range(n)]


def seeds_of(n: int) -> list[int]:
    return [derive_seed(SEED, 0, i) for i in range(n)]


def ours(case: Case, pset, infancy: int | None = None,
         repeats: int = 3) -> tuple[float, int, int, list]:
    """Wall time (the fastest of ``repeats`` identical, seeded runs, as ``timeit`` does: the
    others measure the machine's other load), infancy steps, maturity steps and results of
    one batched generation."""
    pop = population(case.env_id, pset, case.population)
    wall = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = evaluate_population(
            pop, seeds_of(case.population), pset=pset, env_id=case.env_id, learner=case.learner,
            rewardless=REWARDLESS, infancy_episodes=case.infancy if infancy is None else infancy,
            eval_episodes=case.maturity, mask_seed=0,
        )
        wall = min(wall, time.perf_counter() - t0)
    return (wall, sum(r.stats["train_steps"] for r in res),
            sum(r.stats["eval_steps"] for r in res), res)


def raw_rate(env_id: str, rows: int, window: float) -> float:
    """Env-steps/s of our batched physics with random actions (autoresets included)."""
    env = PHYSICS[env_id](rows, max_episode_steps=gym.spec(env_id).max_episode_steps)
    env.reset(seed=0)
    n_actions = int(env.single_action_space.n)
    actions = np.random.default_rng(0).integers(0, n_actions, (64, rows))
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < window:
        for a in actions[:16]:
            env.step(a)
        steps += 16 * rows
    return steps / (time.perf_counter() - t0)


def reference_rate(case: Case, pset) -> float:
    pop = population(case.env_id, pset, case.reference_share)
    t0 = time.perf_counter()
    steps, _ = reference_generation(pop, pset, REWARDLESS, case.infancy, case.maturity, SEED,
                                    env_id=case.env_id, learner_config=case.learner)
    return steps / (time.perf_counter() - t0)


def generation_figures(case: Case, window: float) -> dict:
    pset = make_pset(gym.make(case.env_id))
    wall, train_steps, eval_steps, res = ours(case, pset)
    m_wall, _, m_steps, _ = ours(case, pset, infancy=0)
    raw = raw_rate(case.env_id, case.population * case.maturity, window)
    ref = reference_rate(case, pset)
    rate = (train_steps + eval_steps) / wall
    m_rate = m_steps / m_wall
    return {
        "population": case.population,
        "infancy_episodes": case.infancy,
        "maturity_episodes": case.maturity,
        "seconds": round(wall, 3),
        "env_steps": int(train_steps + eval_steps),
        "steps_per_s": round(rate),
        "maturity_steps_per_s": round(m_rate),
        "raw_steps_per_s": round(raw),
        "reference_steps_per_s": round(ref),
        "ratio_to_raw": round(rate / raw, 3),
        "maturity_ratio_to_raw": round(m_rate / raw, 3),
        "ratio_to_reference": round(rate / ref, 2),
        "mean_fitness": round(float(np.mean([r.fitness[0] for r in res])), 2),
    }


def edqn_vs_sb3(quick: bool) -> dict:
    """Training cost per env step: stacked eDQN (every step a learner step) vs SB3 DQN."""
    cfg = DQNLearner()
    env_id = "CartPole-v0"
    pset = make_pset(gym.make(env_id))
    n = 10 if quick else 30
    pop = [Newborn(gp.PrimitiveTree.from_string("learn", pset)) for _ in range(n)]
    t0 = time.perf_counter()
    res = evaluate_population(pop, seeds_of(n), pset=pset, env_id=env_id, learner=cfg,
                              rewardless=REWARDLESS, infancy_episodes=5 if quick else 10,
                              eval_episodes=1)
    ours_s = time.perf_counter() - t0
    ours_steps = sum(r.stats["train_steps"] for r in res)

    from stable_baselines3 import DQN

    total = 1500 if quick else 6000
    model = DQN(
        "MlpPolicy", gym.make(env_id), learning_rate=cfg.learning_rate,
        buffer_size=cfg.buffer_size, learning_starts=cfg.learning_starts,
        batch_size=cfg.batch_size, train_freq=cfg.train_freq,
        gradient_steps=cfg.gradient_steps, target_update_interval=cfg.target_update_interval,
        max_grad_norm=cfg.max_grad_norm, gamma=cfg.gamma,
        policy_kwargs={"net_arch": list(cfg.hidden)}, seed=SEED, device="cpu", verbose=0,
    )
    t0 = time.perf_counter()
    model.learn(total_timesteps=total)
    sb3_s = time.perf_counter() - t0
    ours_us = ours_s / ours_steps * 1e6
    sb3_us = sb3_s / total * 1e6
    return {
        "edqn_individuals": n,
        "edqn_us_per_step": round(ours_us, 1),
        "sb3_dqn_us_per_step": round(sb3_us, 1),
        "edqn_cost_vs_sb3": round(ours_us / sb3_us, 3),
    }


class _Box:
    """The toolbox entries ``evaluate_generation`` reads."""

    def __init__(self, evaluate_population_fn, map_fn):
        self.evaluate_population = evaluate_population_fn
        self.map = map_fn


def scaling(quick: bool) -> dict:
    """One eQ CartPole-v0 generation of 30 individuals (quick: 10) on 1, 2 workers and Ray."""
    env_id = "CartPole-v0"
    pset = make_pset(gym.make(env_id))
    n = 10 if quick else 30
    fn = partial(evaluate_population, pset=pset, env_id=env_id, learner=QLearner(),
                 rewardless=REWARDLESS, infancy_episodes=10, eval_episodes=100, mask_seed=0)


    def one(map_fn) -> float:
        pop = [EvoRLIndividual(nb) for nb in population(env_id, pset, n)]
        t0 = time.perf_counter()
        evaluate_generation(pop, _Box(fn, map_fn), 0, SEED)
        return time.perf_counter() - t0

    out = {"scaling_population": n, "one_worker_s": round(one(map), 3)}
    with ProcessMap(2) as pmap:
        pmap(abs, [1, 2])  # the pool is up before the clock starts
        out["two_workers_s"] = round(one(pmap), 3)
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        rmap = RayMap()
        rmap(abs, [1, 2])
        out["ray_2_cpus_s"] = round(one(rmap), 3)
    finally:
        ray.shutdown()
    out["speedup_2_workers"] = round(out["one_worker_s"] / out["two_workers_s"], 2)
    out["speedup_ray"] = round(out["one_worker_s"] / out["ray_2_cpus_s"], 2)
    runs = {"1 worker": out["one_worker_s"], "2 workers": out["two_workers_s"],
            "Ray with 2 CPUs": out["ray_2_cpus_s"]}
    best = min(runs, key=runs.get)
    out["full_eq_budget_s"] = round(200 * runs[best] * (30 / n), 1)
    out["full_eq_budget_method"] = (
        f"extrapolated: 200 generations x the measured generation of {n} competent "
        f"individuals on {best} (the fastest of the three here)"
        + (f", scaled x{30 / n:g} to 30 individuals" if n != 30 else "")
    )
    return out


_RSS_CHILD = """
import resource, warnings
warnings.filterwarnings("ignore")
import gymnasium as gym
from deap import creator, gp
from evorl_deap.bt import make_pset
from evorl_deap.evolution.evaluate import Newborn, evaluate_population
from evorl_deap.learners import DQNLearner
pset = make_pset(gym.make("CartPole-v0"))
trees = {trees!r}
pop = [Newborn(gp.PrimitiveTree.from_string(trees[i % len(trees)], pset)) for i in range(30)]
evaluate_population(pop, list(range(30)), pset=pset, env_id="CartPole-v0", learner=DQNLearner(),
                    rewardless=0.3, infancy_episodes={infancy}, eval_episodes={maturity})
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def peak_rss(quick: bool) -> dict:
    infancy, maturity = (2, 10) if quick else (10, 100)
    code = _RSS_CHILD.format(trees=TREES["CartPole-v0"], infancy=infancy, maturity=maturity)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=root)
    kib = int(out.stdout.strip().splitlines()[-1])
    return {"edqn_peak_rss_mib": round(kib / 1024, 1),
            "edqn_rss_generation": f"30 individuals, {infancy} + {maturity} episodes"}


def warm_up() -> None:
    """One tiny generation per learner, so torch's first-call costs are not timed."""
    pset = make_pset(gym.make("CartPole-v0"))
    for learner in (QLearner(), DQNLearner(learning_starts=5, batch_size=4),
                    PPOLearner(n_steps=8, batch_size=4, n_epochs=1)):
        evaluate_population([Newborn(gp.PrimitiveTree.from_string("learn", pset))], [0],
                            pset=pset, env_id="CartPole-v0", learner=learner,
                            infancy_episodes=1, eval_episodes=1)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes (under a minute)")
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore")
    window = 0.3 if args.quick else 1.0
    warm_up()
    figures: dict = {"benchmark": "suite", "mode": "quick" if args.quick else "full",
                     "rewardless": REWARDLESS, "generation": {}}
    print(f"{'env / learner':24s} {'pop':>4s} {'steps/s':>10s} {'raw':>10s} {'gen/raw':>8s} "
          f"{'mat/raw':>8s} {'vs ref':>7s} {'fitness':>8s}")
    for case in cases(args.quick):
        g = generation_figures(case, window)
        figures["generation"][f"{case.env_id}/{case.method}"] = g
        print(f"{case.env_id + ' / ' + case.method:24s} {g['population']:4d} "
              f"{g['steps_per_s']:10d} {g['raw_steps_per_s']:10d} {g['ratio_to_raw']:8.3f} "
              f"{g['maturity_ratio_to_raw']:8.3f} {g['ratio_to_reference']:6.1f}x "
              f"{g['mean_fitness']:8.1f}", flush=True)
    figures.update(edqn_vs_sb3(args.quick))
    print(f"eDQN {figures['edqn_us_per_step']} us/step vs SB3 DQN "
          f"{figures['sb3_dqn_us_per_step']} us/step: {figures['edqn_cost_vs_sb3']}x", flush=True)
    figures.update(scaling(args.quick))
    print(f"eQ generation of {figures['scaling_population']}: 1 worker "
          f"{figures['one_worker_s']} s, 2 workers {figures['two_workers_s']} s, Ray 2 CPUs "
          f"{figures['ray_2_cpus_s']} s", flush=True)
    print(f"full eQ CartPole-v0 budget: {figures['full_eq_budget_s']} s "
          f"({figures['full_eq_budget_method']})", flush=True)
    figures.update(peak_rss(args.quick))
    print(f"peak RSS, eDQN generation ({figures['edqn_rss_generation']}): "
          f"{figures['edqn_peak_rss_mib']} MiB", flush=True)
    deep = deep_infancy(quick=args.quick, verbose=False)
    figures["deep_infancy"] = {"budget": deep["budget"], "summary": deep["summary"],
                               "grad_min_acting_after_gen0": {
                                   f"{r['learner']}/{r['rewardless']:g}/{r['inheritance']}/"
                                   f"{r['seed']}": r["grad_min_acting_after_gen0"]
                                   for r in deep["runs"]}}
    for key, s in deep["summary"].items():
        print(f"deep infancy {key:26s} mean final best {s['mean_final_best']:7.2f} "
              f"({s['runs']} runs, {deep['budget']} episodes)", flush=True)
    figures["physics"] = {"rows_per_s": {e: rows_per_s(e, window / 6, sync_rows=300)
                                         for e in ("Acrobot-v1", "MountainCar-v0")},
                          "first_call_s": first_call_s()}
    for env_id, rows in figures["physics"]["rows_per_s"].items():
        r = rows["300"]
        print(f"row physics {env_id:15s} {rows['3000']['ours']:>12,} rows/s at 3000 rows; at "
              f"300 {r['ours']:,} vs sync {r['sync']:,} ({r['ours'] / r['sync']:.0f}x)",
              flush=True)
    fc = figures["physics"]["first_call_s"]
    print(f"row physics first call: {fc['cached']} s cached, {fc['empty_cache']} s compiling",
          flush=True)
    figures["startup"] = startup(quick=True)
    for name in ("import", "cli_help"):
        r = figures["startup"][name]
        print(f"fresh process {name}: {r['ours_wall_s']} s wall, {r['wall_ratio']}x quicker than "
              f"with torch imported ({r['baseline_wall_s']} s)", flush=True)
    proto = protocol(quick=args.quick, verbose=False)
    figures["protocol"] = {"tables": proto["tables"], "rl_only_lockstep": proto["rl_only_lockstep"],
                           "met": proto["met"]}
    for name, t in proto["tables"].items():
        print(f"protocol {name}: {t['core_hours']} core-hours, {t['wall_hours']} h on 2 workers "
              f"(projected from short runs)", flush=True)
    for row in proto["rl_only_lockstep"]:
        print(f"RL-only {row['learner']} in lockstep ({row['members']} runs): "
              f"{row['speedup']}x the env steps/s of one at a time in one process, "
              f"{row['speedup_workers']}x in {row['workers']} workers", flush=True)
    eq = figures["generation"]["CartPole-v0/eq"]
    measured = {
        "eq_generation_vs_reference": eq["ratio_to_reference"],
        "maturity_vs_raw": eq["maturity_ratio_to_raw"],
        "edqn_cost_vs_sb3": figures["edqn_cost_vs_sb3"],
        "full_eq_budget_s": figures["full_eq_budget_s"],
        "edqn_peak_rss_mib": figures["edqn_peak_rss_mib"],
    }
    lower_is_better = {"edqn_cost_vs_sb3", "full_eq_budget_s", "edqn_peak_rss_mib"}
    figures["targets"] = TARGETS
    figures["met"] = {k: (measured[k] <= t if k in lower_is_better else measured[k] >= t)
                      for k, t in TARGETS.items()}
    for k, t in TARGETS.items():
        print(f"  {k:28s} {measured[k]:>10} target {'<=' if k in lower_is_better else '>='} "
              f"{t:<8} {'met' if figures['met'][k] else 'NOT met'}")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
