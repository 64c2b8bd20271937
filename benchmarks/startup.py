"""Benchmark: what a fresh process pays before it does any work, against eager PyTorch.

Every ``evorl-deap`` command, every pool worker a run spawns and every ``reproduce`` child
starts a fresh interpreter and imports the package. The package imports PyTorch only where a
network learner is built or a network checkpoint is read, so this measures, in fresh
interpreters and side by side (interleaved, the median of the repeats, wall and CPU seconds):

* ``import evorl_deap`` against ``import evorl_deap, torch`` (the cost when torch was eager,
  and what a DQN or PPO process still pays);
* ``python -m evorl_deap --help`` against the same with ``torch`` imported first.

Usage: ``python benchmarks/startup.py [--quick]``. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: ``(name, ours, baseline)``: interpreter arguments of each case and of its baseline.
CASES = (
    ("import", ["-c", "import evorl_deap"], ["-c", "import evorl_deap, torch"]),
    ("cli_help", ["-m", "evorl_deap", "--help"],
     ["-c", "import sys, runpy, torch; sys.argv = ['evorl-deap', '--help']; "
            "runpy.run_module('evorl_deap', run_name='__main__')"]),
)


def once(args: list[str]) -> tuple[float, float]:
    """Wall and CPU seconds (this child's user + system) of one fresh interpreter."""
    before = os.times()
    t0 = time.perf_counter()
    subprocess.run([sys.executable, *args], cwd=ROOT, check=True, stdout=subprocess.DEVNULL,
                   env=dict(os.environ, PYTHONPATH=ROOT))
    wall = time.perf_counter() - t0
    after = os.times()
    cpu = (after.children_user - before.children_user) + (
        after.children_system - before.children_system)
    return wall, cpu


def measure(quick: bool = False) -> dict:
    repeats = 3 if quick else 7
    once(CASES[0][1])  # warm the file cache and numba's kernel cache
    figures: dict = {"repeats": repeats}
    for name, ours, baseline in CASES:
        runs = {"ours": [], "baseline": []}
        for _ in range(repeats):
            runs["ours"].append(once(ours))
            runs["baseline"].append(once(baseline))
        row = {}
        for side, samples in runs.items():
            row[f"{side}_wall_s"] = round(statistics.median(w for w, _ in samples), 2)
            row[f"{side}_cpu_s"] = round(statistics.median(c for _, c in samples), 2)
        row["wall_ratio"] = round(row["baseline_wall_s"] / row["ours_wall_s"], 1)
        row["cpu_ratio"] = round(row["baseline_cpu_s"] / row["ours_cpu_s"], 1)
        figures[name] = row
    return figures


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 repeats instead of 7")
    figures = measure(parser.parse_args(argv).quick)
    for name, _, _ in CASES:
        r = figures[name]
        print(f"{name:9s} {r['ours_wall_s']:5.2f} s wall {r['ours_cpu_s']:5.2f} s CPU; with "
              f"torch {r['baseline_wall_s']:5.2f} s / {r['baseline_cpu_s']:5.2f} s "
              f"({r['wall_ratio']}x wall, {r['cpu_ratio']}x CPU)")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
