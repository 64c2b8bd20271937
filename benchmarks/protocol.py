"""What the paper's full protocol costs on this machine: per cell, per table, and the whole grid.

The grid is ``experiments/grid.json`` (3 envs, every rewardless share, 7 methods, 10 trials,
60,000 training episodes a run; EA-only runs once per env, at share 0, since it never sees the
masked reward). For every env and method this script times one short seeded run at the paper's
preset (``run_one`` into a temporary folder, 30% rewardless where the grid has it) and
extrapolates its seconds per training episode to the full budget (RL-only: divided by the
speed-up its learner measures in lockstep below, since ``reproduce`` trains a cell's RL-only
runs together). Where ``--runs`` names
folders of finished full-budget runs (``reproduce --out``), their measured ``wall_seconds``
replace the extrapolation for those cells: an early generation is not a typical one (CartPole
agents that have learned to balance play 200-step episodes, Acrobot agents that have learned
to swing up play short ones), so the measured runs are the better evidence. The paper's grid
ends each run when solved: a finished run's wall time is what it actually took (however early
it stopped), while an extrapolated cell assumes every run trains its whole budget, an upper
bound.

Also measured, side by side in the same run: what writing a checkpoint after every generation
costs an Acrobot-v1 eQ-learning run against ``reproduce``'s cadence (``CHECKPOINT_SECONDS``);
RL-only throughput per run in lockstep (one
process, and split over ``--workers`` worker processes as ``reproduce`` runs it) against
one at a time, and whether a generation of several EA-only trials evaluated as one larger
population-batched call costs less per individual than each trial's own (it would pay only
where a trial's own batch, ``population x eval_episodes`` maturity rows, is too narrow to fill
the vectorised physics).

Reported per env and method: seconds per run (and where it came from), core-hours of the
method's cells; per table: core-hours and the wall time on ``--workers`` worker processes (the
runs are independent, so the grid divides over workers up to the last, longest run).

With ``--runs``, also each table's *floor*: the least its finished runs could have cost on
this machine, their env steps (training and evaluation) at the env's batched step rate and,
for RL-only DQN, their transitions at the gradient step's bare matrix products, both measured
in this run. A table whose finished runs alone have a floor above the target's core-hours
cannot meet the target here with these settings, whatever the code around the kernels does.
The rates are this run's, so on a machine busy with other work the floors come out high:
``--floors`` measures only them (seconds), to run on an idle machine.

    python benchmarks/protocol.py                    # every env and method, short runs
    python benchmarks/protocol.py --runs /path/to/reproduce/out
    python benchmarks/protocol.py --quick            # CartPole-v0 only, tiny runs (< 1 min)
    python benchmarks/protocol.py --floors --runs /path/to/reproduce/out   # floors only

The last line printed is one JSON object with every figure and the issue's targets.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from benchmarks.physics import kernel_rate  # noqa: E402
from evorl_deap import evolve, make_toolbox  # noqa: E402
from evorl_deap.envs.factory import row_physics  # noqa: E402
from evorl_deap.evolution import evaluate_generation  # noqa: E402
from evorl_deap.evolution.baselines import rl_only  # noqa: E402
from evorl_deap.evolution.rl_lockstep import rl_only_lockstep  # noqa: E402
from evorl_deap.experiments import (  # noqa: E402
    CHECKPOINT_SECONDS,
    FolderError,
    RunConfig,
    find_runs,
    load_grid,
    read_summary,
    run_one,
)
from evorl_deap.experiments.folder import read_config  # noqa: E402
from evorl_deap.learners import DQNLearner  # noqa: E402

SEED = 1
SHARE = 0.3
#: Training episodes of the timed run per method family (full mode, quick mode).
BUDGETS = {"ea": (600, 40), "evo": (1_500, 16), "rl": (300, 20)}
#: Quick mode's sizes: figures that only show the script works.
QUICK_SIZES = {"population_size": 4, "infancy_episodes": 2, "eval_episodes": 5}
FAMILY = {"ea": "ea", "q": "rl", "dqn": "rl", "ppo": "rl", "eq": "evo", "edqn": "evo",
          "eppo": "evo"}
TARGET_HOURS = {"table1": 2.0, "table2": 6.0}
#: Finished runs per (env, method): their ``(config, summary)`` (:func:`finished_runs`).
Finished = dict[tuple[str, str], list[tuple]]
#: Rows of the batched step whose rate sets the physics floor (a generation's maturity: 30
#: individuals x 100 episodes).
FLOOR_ROWS = 3_000


def timed_run(env_id: str, method: str, budget: int, share: float, quick: bool) -> dict:
    """One short seeded run at the paper's preset: seconds per training episode."""
    sizes = QUICK_SIZES if quick else {}
    config = RunConfig(env_id=env_id, method=method, rewardless=0.0 if method == "ea" else share,
                       seed=SEED, budget=budget, preset="paper", **sizes)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = run_one(config, Path(tmp) / config.name, progress=False)
        wall = time.perf_counter() - t0
    episodes = int(summary["episodes"])
    return {"episodes": episodes, "seconds": round(wall, 2),
            "s_per_episode": wall / max(episodes, 1)}


def finished_runs(paths: list[str], budget: int) -> Finished:
    """``(config, summary)`` of the finished full-budget runs of the paper's grid under
    ``paths``, per (env, method). Runs with settings of their own (the ``zoo`` grid's, any env
    kwargs, bins or learner kwargs: a ``settings_name`` other than the preset's) are other
    cells and are left out."""
    out: Finished = defaultdict(list)
    for folder in find_runs(paths):
        try:
            config, summary = read_config(folder), read_summary(folder)
        except FolderError:
            continue
        if config.budget == budget and config.settings_name == "paper":
            out[(config.env_id, config.method)].append((config, summary))
    return out


def finished_costs(finished: Finished) -> dict[tuple[str, str], list[float]]:
    """``wall_seconds`` of each of :func:`finished_runs`' runs."""
    return {key: [float(summary["wall_seconds"]) for _, summary in runs]
            for key, runs in finished.items()}


def cells_of(grid: dict, method: str, env_id: str) -> int:
    """Runs of ``method`` on ``env_id`` in the grid: shares x trials (EA-only: share 0 only)."""
    shares = 1 if method == "ea" else len(grid["envs"][env_id])
    return shares * int(grid["trials"])


def project(grid: dict, per_run: dict[tuple[str, str], float], workers: int) -> dict:
    """Core-hours and wall hours per table, from seconds per run of each (env, method)."""
    tables = {}
    for table in grid["tables"]:
        core = longest = 0.0
        for env_id in grid["envs"]:
            for method in table["methods"]:
                seconds = per_run.get((env_id, method))
                if seconds is None:
                    continue
                core += seconds * cells_of(grid, method, env_id)
                longest = max(longest, seconds)
        wall = max(core / workers, longest)
        tables[table["name"]] = {"core_hours": round(core / 3600, 2),
                                 "wall_hours": round(wall / 3600, 2)}
    return tables


def _timed_group(env_id: str, learner: str, runs, budget: int, eval_episodes: int,
                 barrier=None) -> tuple[int, float, float]:
    """``(env steps summed over the runs, start, end)`` of one lockstep group (``time.monotonic``,
    comparable across processes), after a warm-up (the compiled kernels' first call in a
    process loads them, a fixed cost that would otherwise land on whichever side is timed
    first) and, with a ``barrier``, once every worker has warmed up."""
    rl_only_lockstep(env_id, learner, runs[:2], 1, eval_episodes=1)
    if barrier is not None:
        barrier.wait()
    start = time.monotonic()
    group = rl_only_lockstep(env_id, learner, runs, budget, eval_episodes=eval_episodes)
    return sum(int(log[-1]["steps"]) for _, log in group), start, time.monotonic()


def _group_worker(args: tuple) -> None:
    *job, barrier, queue = args
    queue.put(_timed_group(*job, barrier=barrier))


def _alone_rate(env_id: str, learner: str, runs, budget: int, eval_episodes: int
                ) -> tuple[int, float]:
    """``(env steps, seconds)`` of ``runs`` trained one after another with ``rl_only``."""
    seconds = steps = 0
    for share, seed in runs:
        t0 = time.perf_counter()
        _, log = rl_only(env_id, learner, budget, share, seed, eval_episodes=eval_episodes)
        seconds += time.perf_counter() - t0
        steps += int(log[-1]["steps"])
    return steps, seconds


def _workers_rate(env_id: str, learner: str, runs, budget: int, eval_episodes: int,
                  workers: int) -> float:
    """Env steps/s of ``runs`` split as ``reproduce`` splits a cell's group
    (``runs[i::workers]``, :func:`~evorl_deap.experiments.lockstep_runs.lockstep_groups`),
    one part per worker process (forked, as ``reproduce``'s pool), all started together:
    the steps summed over the parts over the wall time from the first start to the last end."""
    ctx = multiprocessing.get_context("fork")
    parts = [runs[i::workers] for i in range(workers)]
    barrier, queue = ctx.Barrier(len(parts)), ctx.Queue()
    procs = [ctx.Process(target=_group_worker,
                         args=((env_id, learner, part, budget, eval_episodes, barrier, queue),))
             for part in parts]
    for proc in procs:
        proc.start()
    results = [queue.get() for _ in procs]
    for proc in procs:
        proc.join()
    return sum(r[0] for r in results) / (max(r[2] for r in results) - min(r[1] for r in results))


def lockstep_throughput(env_id: str, learner: str, members: int, budget: int, alone: int,
                        eval_episodes: int = 100, workers: int = 2) -> dict:
    """RL-only env steps/s of ``members`` runs in lockstep against runs one at a time.

    The group is a cell's runs (seeds ``0..members-1``, the grid's shares in turn), trained
    twice: as one lockstep in this process, and as ``reproduce --workers {workers}`` trains
    it, split into ``workers`` lockstep groups in as many worker processes at once. ``alone``
    of the runs also train one at a time with ``rl_only`` in this process, half before the
    groups and half after (the machine's load drifts). Each speed-up is the group's env
    steps per second (summed over its runs) over a run's own rate alone: how many times
    sooner a cell's runs finish than one after another. The issue's target ("10x on 2
    cores") is judged on the ``workers`` one, which uses that many cores where a run alone
    uses one.
    """
    shares = load_grid()["envs"][env_id]
    runs = [(shares[i % len(shares)], i) for i in range(members)]
    before = _alone_rate(env_id, learner, runs[:(alone + 1) // 2], budget, eval_episodes)
    steps, start, end = _timed_group(env_id, learner, runs, budget, eval_episodes)
    lock_rate = steps / (end - start)
    split_rate = _workers_rate(env_id, learner, runs, budget, eval_episodes, workers)
    after = _alone_rate(env_id, learner, runs[(alone + 1) // 2:alone], budget, eval_episodes)
    alone_rate = (before[0] + after[0]) / (before[1] + after[1])
    return {"env": env_id, "learner": learner, "members": members, "budget": budget,
            "lockstep_steps_per_s": round(lock_rate, 1),
            "alone_steps_per_s": round(alone_rate, 1),
            "speedup": round(lock_rate / alone_rate, 2), "workers": workers,
            "workers_steps_per_s": round(split_rate, 1),
            "speedup_workers": round(split_rate / alone_rate, 2)}


def trial_batching(env_id: str, population: int, trials: int, ngen: int,
                   eval_episodes: int = 100) -> dict:
    """Would one generation of ``trials`` EA-only trials, evaluated as one population-batched
    call, cost less per individual than each trial's generation alone?

    A population evolved ``ngen`` generations (so its trees play typical, not first-generation,
    episodes) is evaluated as it is and as ``trials`` copies side by side (``population x
    trials`` individuals, ``x eval_episodes`` maturity rows), in the same process.
    """
    tb = make_toolbox(env_id, None, 0.0, seed=SEED, preset="paper",
                      population_size=population, eval_episodes=eval_episodes)
    pop, _, _ = evolve(tb, ngen=ngen, verbose=False)
    cost = {}
    for k in (1, trials):
        group = [tb.clone(ind) for _ in range(k) for ind in pop]
        reps = max(1, trials // k)
        t0 = time.perf_counter()
        for r in range(reps):
            evaluate_generation(group, tb, 10_000 + r, SEED)
        cost[k] = (time.perf_counter() - t0) / (reps * len(group))
    return {"env": env_id, "population": population, "trials": trials,
            "alone_ms_per_individual": round(cost[1] * 1e3, 3),
            "batched_ms_per_individual": round(cost[trials] * 1e3, 3),
            "speedup": round(cost[1] / cost[trials], 2)}


def checkpoint_cadence(env_id: str, learner: str, ngen: int, population: int = 30,
                       eval_episodes: int = 100, reps: int = 2) -> dict:
    """One seeded Evo-RL run of ``ngen`` generations checkpointed after every generation
    (``checkpoint_seconds=0``) against ``reproduce``'s cadence (at most every
    ``CHECKPOINT_SECONDS``), alternating ``reps`` times each; the logbooks must agree."""
    seconds: dict[float, list[float]] = {0.0: [], CHECKPOINT_SECONDS: []}
    logs = {}
    for _ in range(reps):
        for wait in seconds:
            tb = make_toolbox(env_id, learner, SHARE, seed=SEED, preset="paper",
                              population_size=population, eval_episodes=eval_episodes)
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                _, log, _ = evolve(tb, ngen=ngen, verbose=False, checkpoint_seconds=wait,
                                   checkpoint=Path(tmp) / "run.ckpt")
                seconds[wait].append(time.perf_counter() - t0)
            tb.close()
            logs[wait] = str(log)
    every, cadence = min(seconds[0.0]), min(seconds[CHECKPOINT_SECONDS])
    return {"env": env_id, "learner": learner, "generations": ngen, "population": population,
            "every_generation_s": round(every, 2), "cadence_s": round(cadence, 2),
            "cadence_seconds": CHECKPOINT_SECONDS, "speedup": round(every / cadence, 2),
            "same_logbook": len(set(logs.values())) == 1}


def physics_rate(env_id: str, window: float) -> float:
    """Env steps per second of ``env_id``'s batched step (its row physics over
    ``FLOOR_ROWS`` rows, random actions, the best of three windows): the fastest this
    machine's core steps the env, learning, ticks and bookkeeping left out."""
    physics = row_physics(env_id)
    actions = np.random.default_rng(SEED).integers(0, physics.n_actions, (16, FLOOR_ROWS))
    return max(kernel_rate(physics, actions, window, SEED) for _ in range(3))


def dqn_products(env_id: str, members: int, reps: int) -> dict:
    """The matrix products of the paper grid's DQN gradient step (``DQNLearner()`` on
    ``env_id``), batched over ``members`` stacked networks as the stacked learner runs them,
    timed alone (the best of ``reps`` rounds): per layer, the forward product of the online and
    of the target network and the backward products for the weights and (but the first
    layer) the inputs. ``seconds_per_transition`` is their time per member and transition at
    the config's gradient steps per transition: the least a DQN run's learning costs here."""
    config = DQNLearner()
    physics = row_physics(env_id)
    _, obs = physics.vector_reset(SEED, 1)
    dims = [obs.shape[1], *config.hidden, physics.n_actions]
    b, gen = config.batch_size, torch.Generator().manual_seed(SEED)
    shapes, flop = [], 0
    for i, (d_in, d_out) in enumerate(zip(dims, dims[1:])):
        products = [(b, d_in, d_out)] * 3 + ([(b, d_out, d_in)] if i else [])
        shapes += products
        flop += 2 * b * d_in * d_out * len(products)
    pairs = [(torch.randn(members, m, k, generator=gen), torch.randn(members, k, n, generator=gen))
             for m, k, n in shapes]
    best, threads = float("inf"), torch.get_num_threads()
    torch.set_num_threads(1)  # one core, as a stacked learner runs with --workers 2
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(20):
            for x, w in pairs:
                torch.bmm(x, w)
        best = min(best, (time.perf_counter() - t0) / 20)
    torch.set_num_threads(threads)
    per_grad_step = best / members
    steps_per_transition = config.gradient_steps / config.train_freq
    return {"env": env_id, "members": members, "mflop_per_gradient_step": round(flop / 1e6, 3),
            "gflop_per_s": round(flop * members / best / 1e9, 1),
            "seconds_per_transition": per_grad_step * steps_per_transition}


def floors(grid: dict, finished: Finished, rates: dict[str, float], products: dict[str, float],
           workers: int) -> dict:
    """The least the finished runs could have cost here: their env steps (training and
    evaluation, from their summaries) at the env's batched step rate (``rates``), plus, for
    RL-only DQN (whose every training step is a learner transition), their transitions at
    the gradient step's bare matrix products (``products``: seconds per transition). Against
    the runs' own wall times, and per table against the target's core-hours: where the
    floor of a table's finished runs alone is above the target's, no code on this machine
    meets the target with these settings."""
    cells, tables = [], {}
    for table in grid["tables"]:
        floor_s = wall_s = 0.0
        for (env_id, method), runs in sorted(finished.items()):
            if method not in table["methods"]:
                continue
            steps = sum(int(s["steps"]) + int(s["eval_steps"]) for _, s in runs)
            floor = steps / rates[env_id]
            if method == "dqn":
                floor += sum(int(s["steps"]) for _, s in runs) * products[env_id]
            wall = sum(float(s["wall_seconds"]) for _, s in runs)
            floor_s, wall_s = floor_s + floor, wall_s + wall
            cells.append({"env": env_id, "method": method, "runs": len(runs),
                          "env_steps": steps, "floor_core_hours": round(floor / 3600, 3),
                          "core_hours": round(wall / 3600, 3),
                          "over_floor": round(wall / floor, 2) if floor else None})
        target = TARGET_HOURS[table["name"]] * workers
        tables[table["name"]] = {"floor_core_hours": round(floor_s / 3600, 2),
                                 "core_hours": round(wall_s / 3600, 2),
                                 "target_core_hours": target,
                                 "floor_above_target": floor_s / 3600 > target}
    return {"cells": cells, "tables": tables}


def cell_rows(grid: dict, envs, methods, quick: bool, measured: dict, lockstep: dict,
              say) -> tuple[list[dict], dict]:
    """Seconds per run of every env and method: the mean over its grid's runs of the finished
    full-budget runs' wall times (``measured``) and, for the runs not finished yet, the timed
    short run extrapolated to the budget. An RL-only run trains in lockstep with its cell, so
    its extrapolation is divided by the lockstep speed-up measured for its learner
    (``lockstep``). The runs that finish first are those that stop early (solved), so a kind
    whose finished runs alone set its cost would be projected far too cheap."""
    budget = int(grid["budget"])
    per_run, rows = {}, []
    for env_id in envs:
        for method in methods:
            full, small = BUDGETS[FAMILY[method]]
            run = timed_run(env_id, method, small if quick else full, SHARE, quick)
            extrapolated = run["s_per_episode"] * budget
            speedup = lockstep.get(method, 1.0)
            runs = cells_of(grid, method, env_id)
            done = measured.get((env_id, method), [])[:runs]
            rest = runs - len(done)
            seconds = (sum(done) + rest * extrapolated / speedup) / runs
            source = "extrapolated" + (f" / lockstep {speedup}x" if method in lockstep else "")
            if done:
                source = "finished runs" + (f" + {rest} {source}" if rest else "")
            per_run[(env_id, method)] = seconds
            row = {"env": env_id, "method": method, "timed_episodes": run["episodes"],
                   "timed_seconds": run["seconds"],
                   "extrapolated_run_s": round(extrapolated, 1),
                   "finished_runs": len(done), "run_s": round(seconds, 1), "source": source,
                   "core_hours": round(seconds * cells_of(grid, method, env_id) / 3600, 2)}
            rows.append(row)
            say(f"{env_id:15s} {method:5s} {row['timed_episodes']:6d} episodes in "
                f"{row['timed_seconds']:7.1f} s -> {row['run_s']:9.1f} s a run "
                f"({row['source']}), {row['core_hours']:7.2f} core-h for its cells",
                flush=True)
    return rows, per_run


def measure_floors(grid: dict, finished: Finished, workers: int, say) -> dict:
    """:func:`floors` of ``finished`` with the rates measured now, each env's and the DQN
    products'. They are this run's: on a machine busy with other work they come out slow and
    the floors high, so measure on an idle one."""
    seen = sorted({env_id for env_id, _ in finished})
    rates = {env_id: physics_rate(env_id, 0.5) for env_id in seen}
    products = {env_id: dqn_products(env_id, 60, 3) for env_id in seen}
    floor = floors(grid, finished, rates,
                   {env_id: p["seconds_per_transition"] for env_id, p in products.items()},
                   workers)
    for env_id in seen:
        say(f"{env_id}: batched step {rates[env_id]:,.0f} env steps/s at {FLOOR_ROWS} rows; "
            f"DQN gradient products {products[env_id]['gflop_per_s']} GFLOP/s, "
            f"{products[env_id]['seconds_per_transition'] * 1e6:.0f} us a transition")
    for row in floor["cells"]:
        say(f"{row['env']:15s} {row['method']:5s} {row['runs']:3d} finished runs: "
            f"{row['core_hours']:7.2f} core-h, floor {row['floor_core_hours']:7.3f} "
            f"({row['over_floor']}x it)")
    for name, t in floor["tables"].items():
        say(f"{name}, finished runs only: {t['core_hours']} core-hours, floor "
            f"{t['floor_core_hours']} against the target's {t['target_core_hours']} "
            f"core-hours ({'above' if t['floor_above_target'] else 'below'} it)")
    return {**floor, "env_steps_per_s": {e: round(r) for e, r in rates.items()},
            "dqn_products": products}


def measure(quick: bool, runs=(), workers: int = 2, envs=None, methods=None,
            verbose: bool = True) -> dict:
    """Every figure of the benchmark (see the module docstring) as one dict."""
    say = print if verbose else (lambda *a, **k: None)
    grid = load_grid()
    envs = envs or (["CartPole-v0"] if quick else list(grid["envs"]))
    methods = methods or list(grid["methods"])
    finished = finished_runs(list(runs), int(grid["budget"])) if runs else {}
    measured = finished_costs(finished)
    lock = []
    for learner in ("q", "dqn", "ppo"):
        members = 6 if quick else 60
        lock_budget = 10 if quick else (40 if learner == "dqn" else 200)
        row = lockstep_throughput("CartPole-v0", learner, members, lock_budget, alone=2,
                                  eval_episodes=5 if quick else 100, workers=workers)
        lock.append(row)
        say(f"RL-only {learner} on CartPole-v0: {members} runs in lockstep "
            f"{row['lockstep_steps_per_s']:.0f} env steps/s in one process, "
            f"{row['workers_steps_per_s']:.0f} in {workers} workers, against "
            f"{row['alone_steps_per_s']:.0f} one at a time: {row['speedup']}x, "
            f"{row['speedup_workers']}x", flush=True)
    rows, per_run = cell_rows(grid, envs, methods, quick, measured,
                              {r["learner"]: r["speedup"] for r in lock}, say)
    tables = project(grid, per_run, workers)
    for name, t in tables.items():
        say(f"{name}: {t['core_hours']} core-hours, {t['wall_hours']} h on {workers} "
            f"workers (target {TARGET_HOURS[name]} h)")
    batching = []
    for env_id in envs:
        row = trial_batching(env_id, 4 if quick else 30, 10, 2 if quick else 10,
                             eval_episodes=5 if quick else 100)
        batching.append(row)
        say(f"EA-only on {env_id}: {row['trials']} trials' generations as one batch "
            f"{row['batched_ms_per_individual']} ms an individual against "
            f"{row['alone_ms_per_individual']} ms alone: {row['speedup']}x", flush=True)
    cadence = checkpoint_cadence("Acrobot-v1", "q", 2 if quick else 8, 10 if quick else 30,
                                 5 if quick else 100)
    say(f"Checkpoints, eQ-learning on Acrobot-v1, {cadence['generations']} generations of "
        f"{cadence['population']}: {cadence['every_generation_s']} s written every generation, "
        f"{cadence['cadence_s']} s at most every {CHECKPOINT_SECONDS:.0f} s: "
        f"{cadence['speedup']}x (same logbook: {cadence['same_logbook']})", flush=True)
    floor = measure_floors(grid, finished, workers, say) if finished else None
    dqn = next(r["speedup_workers"] for r in lock if r["learner"] == "dqn")
    return {
        "benchmark": "protocol", "quick": quick, "workers": workers,
        "budget": grid["budget"], "trials": grid["trials"], "cells": rows, "tables": tables,
        "rl_only_lockstep": lock, "trial_batching": batching, "checkpoints": cadence,
        "floors": floor,
        "targets_hours": TARGET_HOURS,
        "met": {**{name: t["wall_hours"] <= TARGET_HOURS[name] for name, t in tables.items()},
                "dqn_lockstep_10x": dqn >= 10.0},
    }


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="CartPole-v0 only, tiny runs")
    parser.add_argument("--runs", nargs="*", default=[],
                        help="folders of finished full-budget runs whose wall times to use")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--envs", nargs="*", default=None)
    parser.add_argument("--methods", nargs="*", default=None)
    parser.add_argument("--floors", action="store_true",
                        help="only the floors of the finished runs under --runs (seconds)")
    args = parser.parse_args(argv)
    if args.floors:
        if not args.runs:
            parser.error("--floors needs --runs")
        grid = load_grid()
        result = {"benchmark": "protocol-floors", "workers": args.workers,
                  "floors": measure_floors(grid, finished_runs(args.runs, int(grid["budget"])),
                                           args.workers, print)}
    else:
        result = measure(args.quick, args.runs, args.workers, args.envs, args.methods)
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
