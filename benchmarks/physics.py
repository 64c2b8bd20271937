"""Rows/s of the compiled row physics against gymnasium, side by side, and what a generation costs.

Three parts, one run:

* Rows stepped per second by each env's :class:`~evorl_deap.envs.rows.RowPhysics`
  (``step_cols``: state update, termination and observation of every row, a numba kernel
  per env) at 30, 300 and 3,000 rows, against gymnasium's ``gym.make_vec(id, n,
  vectorization_mode="sync")`` and one ``gym.make`` env stepped in the same run with the same
  random actions (interleaved windows, the median of three; gymnasium's figures include its
  wrappers and autoreset, ours the bare step).
* The first call's cost in a fresh process: with the kernels' on-disk cache (what every
  process pays after the first) and with an empty cache (a fresh clone's first run compiles).
* Seconds per eQ generation at the paper's settings (``make_toolbox(env, "q",
  preset="paper", rewardless=0.3, seed=1)``, generations 0-2, CPU seconds of this process) for
  Acrobot-v1 and MountainCar-v0, and the paper's 60,000 training episodes (200 generations of
  30 x 10 infancy episodes) projected from them on one core: an upper bound, as the first
  generations' episodes run longest.

Usage: ``python benchmarks/physics.py [--quick]``. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import warnings

import gymnasium as gym
import numpy as np

from evorl_deap.envs.factory import row_physics
from evorl_deap.evolution.toolbox import evolve, make_toolbox

ENV_IDS = ("Acrobot-v1", "MountainCar-v0", "CartPole-v0")
ROWS = (30, 300, 3000)
GENERATION_ENVS = ("Acrobot-v1", "MountainCar-v0")
FULL_GENERATIONS = 200
_FIRST_CALL = """
import time, numpy as np
t0 = time.perf_counter()
from evorl_deap.envs.factory import row_physics
t1 = time.perf_counter()
for env_id in ("Acrobot-v1", "MountainCar-v0"):
    p = row_physics(env_id)
    cols, _ = p.vector_reset(0, 4)
    p.step_cols(cols, np.zeros(4, dtype=np.int64))
print(time.perf_counter() - t1)
"""


def rows_rate(step, start, actions: np.ndarray, n: int, window: float) -> float:
    """Rows per second of ``step(state, actions[k])`` over ``n`` rows for ``window`` seconds."""
    state, k, steps = start, len(actions), 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < window:
        state = step(state, actions[steps % k])
        steps += 1
    return steps * n / (time.perf_counter() - t0)


def kernel_rate(physics, actions: np.ndarray, window: float, seed: int = 0) -> float:
    """Rows per second of ``physics.step_cols`` over ``actions.shape[1]`` rows reset with
    ``seed``, stepping with ``actions[k]`` in turn for ``window`` seconds, after a first call
    that loads the compiled kernel."""
    n = actions.shape[1]
    cols, _ = physics.vector_reset(seed, n)
    physics.step_cols(cols, actions[0])
    return rows_rate(lambda c, a: physics.step_cols(c, a)[0], cols, actions, n, window)


def _single_rate(env, actions: np.ndarray, window: float) -> float:
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < window:
        for a in actions[:64]:
            if env.step(int(a))[2]:
                env.reset()
        steps += 64
    return steps / (time.perf_counter() - t0)


def rows_per_s(env_id: str, window: float, sync_rows: int,
               repeats: int = 3) -> dict[str, dict[str, int]]:
    """``{n: {"ours", "sync", "single"}}`` rows (env steps) per second; gymnasium's vector
    env only up to ``sync_rows`` rows (its rate per row does not grow with the rows)."""
    physics = row_physics(env_id)
    single = gym.make(env_id)
    single.reset(seed=0)
    rng = np.random.default_rng(0)
    out = {}
    for n in ROWS:
        actions = rng.integers(0, physics.n_actions, (16, n))
        sync = gym.make_vec(env_id, n, vectorization_mode="sync") if n <= sync_rows else None
        if sync is not None:
            sync.reset(seed=0)
        samples: dict[str, list[float]] = {"ours": [], "single": []}
        if sync is not None:
            samples["sync"] = []
        for _ in range(repeats):
            samples["ours"].append(kernel_rate(physics, actions, window))
            if sync is not None:
                samples["sync"].append(rows_rate(
                    lambda s, a, env=sync: env.step(a), None, actions, n, window))
            samples["single"].append(_single_rate(single, actions[:, 0], window / 2))
        if sync is not None:
            sync.close()
        out[str(n)] = {k: round(statistics.median(v)) for k, v in samples.items()}
    return out


def first_call_s() -> dict[str, float]:
    """Seconds of the first Acrobot and MountainCar step in a fresh process (import excluded)."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, PYTHONPATH=root)

    def run(extra: dict) -> float:
        out = subprocess.run([sys.executable, "-c", _FIRST_CALL], capture_output=True,
                             text=True, check=True, cwd=root, env=dict(env, **extra))
        return round(float(out.stdout.strip().splitlines()[-1]), 2)

    with tempfile.TemporaryDirectory() as cache:
        cold = run({"NUMBA_CACHE_DIR": cache})
    # rows_per_s ran first in this process and so filled the package's own cache.
    return {"cached": run({}), "empty_cache": cold}


def generation_s(env_id: str, ngen: int) -> float:
    """CPU seconds per generation of a seeded paper-preset eQ run (generations 0..ngen)."""
    toolbox = make_toolbox(env_id, learner="q", preset="paper", rewardless=0.3, seed=1)
    t0 = time.process_time()
    evolve(toolbox, ngen=ngen, verbose=False)
    return (time.process_time() - t0) / (ngen + 1)


def measure(quick: bool) -> dict:
    window = 0.05 if quick else 0.3
    sync_rows = 300 if quick else max(ROWS)
    figures: dict = {"rows_per_s": {e: rows_per_s(e, window, sync_rows) for e in ENV_IDS}}
    figures["ratio_vs_sync"] = {
        e: {n: round(r["ours"] / r["sync"], 1) for n, r in rows.items() if "sync" in r}
        for e, rows in figures["rows_per_s"].items()}
    figures["ratio_vs_single"] = {
        e: {n: round(r["ours"] / r["single"], 1) for n, r in rows.items()}
        for e, rows in figures["rows_per_s"].items()}
    figures["first_call_s"] = first_call_s()
    ngen = 0 if quick else 2
    figures["eq_generation_cpu_s"] = {e: round(generation_s(e, ngen), 2)
                                      for e in GENERATION_ENVS}
    figures["eq_generations_timed"] = ngen + 1
    figures["projected_full_eq_run_min"] = {
        e: round(s * FULL_GENERATIONS / 60, 1) for e, s in figures["eq_generation_cpu_s"].items()}
    return figures


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short windows (< 60 s)")
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    figures = measure(args.quick)
    print(f"{'env':<16}{'rows':>6}{'ours rows/s':>14}{'sync':>12}{'single':>10}"
          f"{'x sync':>9}{'x single':>10}")
    for env_id, rows in figures["rows_per_s"].items():
        for n, r in rows.items():
            ratio = figures["ratio_vs_sync"][env_id].get(n)
            sync = f"{r['sync']:,}" if "sync" in r else "-"
            ratio_text = "" if ratio is None else f"{ratio:.1f}x"
            print(f"{env_id:<16}{n:>6}{r['ours']:>14,}{sync:>12}{r['single']:>10,}"
                  f"{ratio_text:>9}"
                  f"{figures['ratio_vs_single'][env_id][n]:>9.1f}x")
    fc = figures["first_call_s"]
    print(f"first call in a fresh process: {fc['cached']} s cached, {fc['empty_cache']} s "
          f"with an empty cache (compiling)")
    for env_id, s in figures["eq_generation_cpu_s"].items():
        print(f"eQ generation {env_id}: {s} CPU s; {FULL_GENERATIONS} generations (60,000 "
              f"training episodes) about {figures['projected_full_eq_run_min'][env_id]} min "
              f"on one core")
    figures["quick"] = args.quick
    print(json.dumps(figures, sort_keys=True))


if __name__ == "__main__":
    main()
