"""Env-steps per second of the batched environments against gymnasium, side by side.

For each paper environment and num_envs in (1, 100, 1000) this measures, in one run and with
the variants interleaved: our batched backend (``make_vec_env``'s inner env: our numpy
Acrobot / MountainCar, gymnasium's CartPoleVectorEnv), the same wrapped in the rewardless
mask (30% rewardless), gymnasium's ``SyncVectorEnv`` and one ``gym.make`` env. Random
actions, autoresets included. Each figure is the median of three timed windows.

Targets: at num_envs=100, Acrobot and MountainCar >= 20x SyncVectorEnv; the rewardless mask
costs < 20% on the batched path.

Usage: ``python benchmarks/envs.py [--quick]``. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
import warnings

import gymnasium as gym
import numpy as np

from evorl_deap.envs import make_vec_env

ENV_IDS = ("CartPole-v0", "CartPole-v1", "Acrobot-v1", "MountainCar-v0")
NUM_ENVS = (1, 100, 1000)
TARGET_RATIO = 20.0
TARGET_COST = 0.20


def _vec_rate(env, n: int, actions: np.ndarray, window: float) -> float:
    steps = 0
    k = len(actions)
    start = time.perf_counter()
    while True:
        for i in range(16):
            env.step(actions[(steps + i) % k])
        steps += 16
        elapsed = time.perf_counter() - start
        if elapsed >= window:
            return steps * n / elapsed


def _single_rate(env, actions: np.ndarray, window: float) -> float:
    steps = 0
    k = len(actions)
    start = time.perf_counter()
    while True:
        for i in range(64):
            _, _, term, trunc, _ = env.step(int(actions[(steps + i) % k]))
            if term or trunc:
                env.reset()
        steps += 64
        elapsed = time.perf_counter() - start
        if elapsed >= window:
            return steps / elapsed


def measure(env_id: str, window: float, repeats: int = 3) -> dict[int, dict[str, float]]:
    rng = np.random.default_rng(0)
    single = gym.make(env_id)
    single.reset(seed=0)
    n_actions = single.action_space.n
    results: dict[int, dict[str, float]] = {}
    for n in NUM_ENVS:
        actions = rng.integers(0, n_actions, (64, n))
        wrapped = make_vec_env(env_id, n, rewardless=0.3, seed=0)
        raw = wrapped.env
        wrapped.reset(seed=0)
        sync = gym.make_vec(env_id, n, vectorization_mode="sync")
        sync.reset(seed=0)
        # Sync at n=1000 is slow; a shorter window keeps --quick within budget.
        sync_window = window if n < 1000 else window / 2
        samples: dict[str, list[float]] = {k: [] for k in ("ours", "ours_rewardless", "sync")}
        for _ in range(repeats):
            samples["ours"].append(_vec_rate(raw, n, actions, window))
            samples["ours_rewardless"].append(_vec_rate(wrapped, n, actions, window))
            samples["sync"].append(_vec_rate(sync, n, actions, sync_window))
        results[n] = {k: statistics.median(v) for k, v in samples.items()}
        sync.close()
    single_rates = [_single_rate(single, rng.integers(0, n_actions, 256), window)
                    for _ in range(repeats)]
    for n in NUM_ENVS:
        results[n]["single"] = statistics.median(single_rates)
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short timing windows (< 60 s)")
    args = parser.parse_args()
    window = 0.08 if args.quick else 0.4
    warnings.filterwarnings("ignore", category=DeprecationWarning)

    table = {env_id: measure(env_id, window) for env_id in ENV_IDS}

    header = (f"{'env':<15}{'n':>6}{'ours':>13}{'ours+mask':>13}{'sync':>11}{'single':>11}"
              f"{'x sync':>9}{'mask cost':>11}")
    print(header)
    print("-" * len(header))
    figures: dict[str, dict] = {"steps_per_s": {}, "ratio_vs_sync": {}, "rewardless_cost": {}}
    for env_id, rows in table.items():
        figures["steps_per_s"][env_id] = {}
        figures["ratio_vs_sync"][env_id] = {}
        figures["rewardless_cost"][env_id] = {}
        for n, r in rows.items():
            ratio = r["ours"] / r["sync"]
            cost = r["ours"] / r["ours_rewardless"] - 1.0
            figures["steps_per_s"][env_id][str(n)] = {k: round(v) for k, v in r.items()}
            figures["ratio_vs_sync"][env_id][str(n)] = round(ratio, 2)
            figures["rewardless_cost"][env_id][str(n)] = round(cost, 3)
            print(f"{env_id:<15}{n:>6}{r['ours']:>13,.0f}{r['ours_rewardless']:>13,.0f}"
                  f"{r['sync']:>11,.0f}{r['single']:>11,.0f}{ratio:>8.1f}x{cost:>10.0%}")
    ratio_ok = {e: figures["ratio_vs_sync"][e]["100"] >= TARGET_RATIO
                for e in ("Acrobot-v1", "MountainCar-v0")}
    cost_ok = {e: {n: c < TARGET_COST for n, c in figures["rewardless_cost"][e].items()
                   if n != "1"} for e in ENV_IDS}
    figures["targets"] = {"ratio_vs_sync_at_100": TARGET_RATIO, "rewardless_cost": TARGET_COST}
    figures["meets_ratio_target"] = ratio_ok
    figures["meets_cost_target"] = cost_ok
    figures["quick"] = args.quick
    print()
    print("ratio target (n=100, >= 20x sync):",
          ", ".join(f"{e} {'ok' if ok else 'MISSED'}" for e, ok in ratio_ok.items()))
    print(json.dumps(figures, sort_keys=True))


if __name__ == "__main__":
    main()
