"""Benchmark: compiled behaviour-tree ticks against a DEAP ``gp.compile``d baseline.

For random CartPole-v1 trees of 10-60 nodes (from ``gen_bt``) this measures, in one run and
on the same float32 observations:

* scalar ticks/s of ``Instinct.__call__(obs)``;
* ticks/s of a DEAP ``gp.compile``d if-then-else tree of the same size, called as
  ``f(*obs.tolist())`` (the fastest way to feed it an env observation, docs/design.rst);
* batched observations/s of ``Instinct.batch`` at n=100.

Targets: scalar within 2x of the baseline (ratio >= 0.5); batched >= 10x scalar per obs.
The last line printed is one JSON object of the figures.

Usage: ``python benchmarks/bt_tick.py [--quick]``
"""

from __future__ import annotations

import argparse
import json
import operator
import random
import statistics
import time

import gymnasium as gym
import numpy as np
from deap import gp

from evorl_deap.bt import compile_bt, gen_bt, make_pset


def if_then_else(condition: bool, yes: int, no: int) -> int:
    return yes if condition else no


def baseline_pset(n_features: int) -> gp.PrimitiveSetTyped:
    pset = gp.PrimitiveSetTyped("baseline", [float] * n_features, int)
    pset.addPrimitive(if_then_else, [bool, int, int], int)
    pset.addPrimitive(operator.le, [float, float], bool, name="le")
    pset.addPrimitive(operator.gt, [float, float], bool, name="gt")
    return pset


def baseline_text(size: int, n_features: int, n_actions: int, rng: random.Random) -> str:
    """An if-then-else tree of about ``size`` nodes (each branch point is 4 nodes + leaves)."""
    k = max(1, round((size - 1) / 5))

    def build(k: int) -> str:
        if k == 0:
            return str(rng.randrange(n_actions))
        left = rng.randint(0, k - 1)
        cond = f"{rng.choice(['le', 'gt'])}(ARG{rng.randrange(n_features)}, " \
               f"{round(rng.uniform(-0.5, 0.5), 4)!r})"
        return f"if_then_else({cond}, {build(left)}, {build(k - 1 - left)})"

    return build(k)


def rate(fn, args_list, repeat: int) -> float:
    """Median calls/s over ``repeat`` passes of ``fn`` over ``args_list``."""
    rates = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for a in args_list:
            fn(a)
        rates.append(len(args_list) / (time.perf_counter() - t0))
    return statistics.median(rates)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer trees and passes")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    n_trees, n_obs, repeat = (12, 2000, 3) if args.quick else (40, 5000, 5)

    env = gym.make("CartPole-v1")
    pset = make_pset(env)
    spec = pset.bt_spec
    base = baseline_pset(spec.n_features)
    random.seed(args.seed)
    rng = random.Random(args.seed)
    np_rng = np.random.default_rng(args.seed)
    lows = np.array([r[0] for r in spec.ranges]) * 0.3
    obs = np_rng.uniform(lows, -lows, size=(n_obs, spec.n_features)).astype(np.float32)
    rows = list(obs)
    batches = [obs[i:i + 100] for i in range(0, n_obs - 99, 100)]

    # the same number of trees in each size band, so 10-60 nodes are covered evenly
    bands = [(10, 20), (21, 35), (36, 60)]
    per_band = n_trees // len(bands)
    trees, counts = [], [0] * len(bands)
    while len(trees) < per_band * len(bands):
        tree = gp.PrimitiveTree(gen_bt(pset, 2, 7))
        for b, (lo, hi) in enumerate(bands):
            if lo <= len(tree) <= hi and counts[b] < per_band:
                counts[b] += 1
                trees.append(tree)

    table = []
    for tree in trees:
        instinct = compile_bt(tree, pset)
        f = gp.compile(baseline_text(len(tree), spec.n_features, spec.n_actions, rng), base)

        def call_base(o, f=f):
            return f(*o.tolist())

        scalar = rate(instinct, rows, repeat)
        baseline = rate(call_base, rows, repeat)
        instinct.batch(batches[0])  # the lookup table is built on first use
        batched = rate(instinct.batch, batches, repeat) * 100
        table.append((len(tree), instinct.n_conditions, scalar, baseline, batched))

    print(f"{'nodes':>5} {'conds':>5} {'scalar/s':>11} {'gp.compile/s':>13} "
          f"{'ratio':>6} {'batch obs/s':>12} {'b/s':>6}")
    for size, m, s, b, bb in table:
        print(f"{size:5d} {m:5d} {s:11,.0f} {b:13,.0f} {s / b:6.2f} {bb:12,.0f} {bb / s:6.1f}")
    scalar = statistics.median(r[2] for r in table)
    baseline = statistics.median(r[3] for r in table)
    batched = statistics.median(r[4] for r in table)
    ratio_scalar = statistics.median(r[2] / r[3] for r in table)
    ratio_batch = statistics.median(r[4] / r[2] for r in table)
    worst_scalar = min(r[2] / r[3] for r in table)
    worst_batch = min(r[4] / r[2] for r in table)
    print(f"median: scalar {scalar:,.0f} ticks/s, gp.compile {baseline:,.0f} ticks/s "
          f"(scalar/baseline {ratio_scalar:.2f}, target >= 0.5), batched {batched:,.0f} obs/s "
          f"(batched/scalar {ratio_batch:.1f}, target >= 10)")
    print(json.dumps({
        "trees": len(table),
        "sizes": [min(r[0] for r in table), max(r[0] for r in table)],
        "scalar_ticks_per_s": round(scalar),
        "gp_compile_ticks_per_s": round(baseline),
        "scalar_over_gp_compile": round(ratio_scalar, 3),
        "scalar_over_gp_compile_worst": round(worst_scalar, 3),
        "batched_obs_per_s_n100": round(batched),
        "batched_over_scalar": round(ratio_batch, 2),
        "batched_over_scalar_worst": round(worst_batch, 2),
        "target_scalar_over_gp_compile": 0.5,
        "target_batched_over_scalar": 10.0,
        "quick": bool(args.quick),
    }))


if __name__ == "__main__":
    main()
