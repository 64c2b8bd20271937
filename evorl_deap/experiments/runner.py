"""Run one configuration into its run folder, or a whole grid of them.

:func:`run_one` dispatches on the method: Evo-RL (``eq``, ``edqn``, ``eppo``) and EA-only
(``ea``) run through :func:`~evorl_deap.make_toolbox` and :func:`~evorl_deap.evolve` with a
checkpoint after every generation, so Ctrl-C leaves a run that ``resume=True`` finishes with
the logbook of an uninterrupted run; RL-only (``q``, ``dqn``, ``ppo``) runs through
:func:`~evorl_deap.rl_only` with a checkpoint after every evaluation, resumed the same way.
:func:`run_grid` runs many
configurations, skipping finished ones, serially, over a process pool or as Ray tasks.
"""

from __future__ import annotations

import contextlib
import dataclasses
import signal
import sys
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from evorl_deap.envs import env_spec
from evorl_deap.evolution import PRESETS, evolve, make_toolbox, rl_only
from evorl_deap.experiments import folder as fs
from evorl_deap.experiments.spec import RunConfig
from evorl_deap.learners import save_state

__all__ = ["Progress", "run_grid", "run_one"]


class Progress:
    """A tqdm bar over training episodes and one printed line per generation.

    :param total: the run's budget in training episodes.
    :param label: the bar's title (the run's name).
    :param enabled: ``False`` prints and draws nothing (grid workers, tests).
    :param folder: the run folder, whose logbook files are rewritten after every generation.
    """

    def __init__(self, total: int, label: str, enabled: bool = True, folder: Path | None = None):
        self.enabled = enabled
        self.folder = folder
        self.bar = None
        self.out = sys.stdout
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="ep", desc=label, dynamic_ncols=True,
                            file=sys.stderr, leave=False)

    def advance(self, episodes: int) -> None:
        if self.bar is not None:
            self.bar.update(max(episodes - self.bar.n, 0))

    def line(self, text: str) -> None:
        if self.bar is not None:
            self.bar.write(text, file=self.out)
        elif self.enabled:
            print(text, file=self.out, flush=True)

    def on_generation(self, gen: int, population, logbook) -> None:
        """``ea_evorl``'s hook: write the logbook so far, print a line, move the bar."""
        if self.folder is not None:
            fs.write_logbook(self.folder, logbook)
        row = logbook[-1]
        fit = logbook.chapters["fitness"][-1]
        inst = logbook.chapters["instinct"][-1]
        size = logbook.chapters["size"][-1]
        self.line(
            f"gen {gen:>4d}  episodes {row['episodes']:>8,d}  best {fit['max']:>9.2f}  "
            f"avg {fit['avg']:>9.2f}  instinct {inst['avg']:.2f}  size {size['avg']:.1f}"
        )
        self.advance(int(row["episodes"]))

    def on_eval(self, point: int, logbook) -> None:
        """``rl_only``'s hook: write the logbook so far, print a line, move the bar."""
        if self.folder is not None:
            fs.write_logbook(self.folder, logbook)
        row = logbook[-1]
        self.line(
            f"eval {point:>4d}  episodes {row['episodes']:>8,d}  steps {row['steps']:>10,d}  "
            f"greedy return {logbook.chapters['fitness'][-1]['max']:>9.2f}"
        )
        self.advance(int(row["episodes"]))

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _threshold(env_id: str) -> float | None:
    value = env_spec(env_id).reward_threshold
    return None if value is None else float(value)


def _solved_at(rows: list[dict], threshold: float | None) -> int | None:
    if threshold is None:
        return None
    for row in rows:
        if row.get("fitness_max") is not None and row["fitness_max"] >= threshold:
            return int(row["episodes"])
    return None


@contextlib.contextmanager
def _sigint_ignored():
    """Worker processes forked inside this block ignore SIGINT: Ctrl-C reaches only the main
    process, which checkpoints and stops the pool (no worker tracebacks)."""
    try:
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread: nothing to protect
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _resolved(config: RunConfig, toolbox=None) -> dict[str, Any]:
    from evorl_deap import __version__

    data: dict[str, Any] = {
        "run": config.to_dict(),
        "name": config.name,
        "family": config.family,
        "ngen": config.ngen,
        "generation_cost": config.generation_cost,
        "preset_params": dataclasses.asdict(PRESETS[config.preset]),
        "evorl_deap": __version__,
    }
    if toolbox is not None:
        s = toolbox.settings
        data["preset_params"] = dataclasses.asdict(s.params)
        data["learner"] = repr(s.learner)
    return data


def _evolve(config: RunConfig, folder: Path, resume: bool, progress: Progress, workers: int,
            ray_address: str | None):
    with _sigint_ignored():
        toolbox = make_toolbox(
            config.env_id, learner=config.learner, rewardless=config.rewardless,
            seed=config.seed, preset=config.preset, workers=workers, ray_address=ray_address,
            population_size=config.population_size, infancy_episodes=config.infancy_episodes,
            eval_episodes=config.eval_episodes, **config.toolbox_kwargs,
        )
    fs.write_json(folder / fs.CONFIG, _resolved(config, toolbox))
    pmap = getattr(toolbox.map, "func", None)
    with contextlib.ExitStack() as stack:
        if hasattr(pmap, "__exit__"):
            stack.enter_context(pmap)  # a pool is terminated, not joined, on Ctrl-C
        pop, logbook, hof = evolve(
            toolbox, ngen=config.ngen, budget=config.budget, verbose=False,
            checkpoint=folder / fs.CHECKPOINT, resume=resume,
            on_generation=progress.on_generation,
        )
    best = hof[0]
    (folder / fs.TREE).write_text(str(best) + "\n")
    from evorl_deap.bt import render

    (folder / fs.TREE_RENDER).write_text(render(best, toolbox.pset) + "\n")
    (folder / fs.TREE_DOT).write_text(render(best, toolbox.pset, fmt="dot") + "\n")
    if best.learned is not None:
        save_state(folder / fs.LEARNED, best.learned)
    stats = dict(best.stats or {})
    return logbook, {
        "best_fitness": float(best.fitness.values[0]),
        "best_tree": str(best),
        "best_instinct_ratio": float(stats.get("instinct_ratio", 0.0)),
        "best_size": len(best),
    }


def _rl(config: RunConfig, folder: Path, resume: bool, progress: Progress):
    fs.write_json(folder / fs.CONFIG, _resolved(config))
    eval_every = min(config.generation_cost, config.budget)
    state, logbook = rl_only(
        config.env_id, config.learner, config.budget, config.rewardless, config.seed,
        eval_every=eval_every, eval_episodes=config.eval_episodes,
        exploration=PRESETS[config.preset].exploration, checkpoint=folder / fs.CHECKPOINT,
        resume=resume, on_eval=progress.on_eval, **config.toolbox_kwargs,
    )
    save_state(folder / fs.LEARNED, state)
    last = logbook.chapters["fitness"][-1]["max"]
    return logbook, {"best_fitness": float(last), "best_tree": None,
                     "best_instinct_ratio": 0.0, "best_size": 0}


def run_one(
    config: RunConfig,
    folder: str | Path,
    *,
    resume: bool = False,
    force: bool = False,
    workers: int = 1,
    ray_address: str | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Run ``config`` into ``folder`` and return its summary (also ``summary.json``).

    :param resume: continue an unfinished run in ``folder`` (a finished one is returned as is).
    :param force: replace whatever run ``folder`` holds.
    :param workers: processes for the generation's evaluations (1: serial).
    :param ray_address: evaluate on this Ray cluster instead (``"local"``: start one here).
    :param progress: draw a progress bar and print one line per generation.
    :raises FolderError: if ``folder`` holds another run, or this one without ``resume``.
    :raises KeyboardInterrupt: after the checkpoint is written, on Ctrl-C.
    """
    folder = Path(folder)
    state = fs.prepare_folder(folder, config, resume=resume, force=force)
    if state == "done":
        return fs.read_summary(folder)
    bar = Progress(config.budget, config.name, enabled=progress, folder=folder)
    start = time.perf_counter()
    try:
        if config.family == "rl":
            logbook, best = _rl(config, folder, state == "resume", bar)
        else:
            logbook, best = _evolve(config, folder, state == "resume", bar, workers, ray_address)
    finally:
        bar.close()
    fs.write_logbook(folder, logbook)
    rows = fs.flatten_logbook(logbook)
    last = rows[-1]
    threshold = _threshold(config.env_id)
    final = last.get("fitness_max")
    summary = {
        "name": config.name,
        "status": "finished",
        **{k: v for k, v in config.to_dict().items()},
        "generations": len(rows),
        "episodes": int(last["episodes"]),
        "steps": int(last["steps"]),
        "eval_steps": int(last["eval_steps"]),
        "final_best": final,
        "final_avg": last.get("fitness_avg"),
        "final_instinct_ratio": last.get("instinct_avg", 0.0),
        "reward_threshold": threshold,
        "solved": bool(threshold is not None and final is not None and final >= threshold),
        "solved_at": _solved_at(rows, threshold),
        "wall_seconds": round(time.perf_counter() - start, 3),
        **best,
    }
    fs.write_json(folder / fs.SUMMARY, summary)
    return summary


def _grid_job(args: tuple) -> tuple[str, str]:
    config, folder, resume = args
    try:
        run_one(config, folder, resume=resume, progress=False)
    except fs.FolderError as exc:
        return config.name, f"skipped: {exc}"
    return config.name, "finished"


def run_grid(
    configs: Iterable[RunConfig],
    root: str | Path,
    *,
    workers: int = 1,
    ray_address: str | None = None,
    on_done: Callable[[str, str], None] | None = None,
) -> dict[str, str]:
    """Run every configuration into ``root/<config.name>``; finished runs are skipped and
    unfinished ones resumed.

    :param workers: runs side by side in a process pool (each run evaluates serially).
    :param ray_address: run each configuration as a Ray task on this cluster instead.
    :param on_done: called as ``on_done(name, status)`` as each run ends.
    :returns: ``{name: "finished" | "skipped (finished before)" | "skipped: ..."}``.
    """
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    done: dict[str, str] = {}
    todo = []
    for config in configs:
        folder = root / config.name
        if fs.is_finished(folder, config):
            done[config.name] = "skipped (finished before)"
            if on_done is not None:
                on_done(config.name, done[config.name])
        else:
            todo.append((config, folder, (folder / fs.CONFIG).exists()))

    def finish(name: str, status: str) -> None:
        done[name] = status
        if on_done is not None:
            on_done(name, status)

    if ray_address is not None:
        import ray

        if not ray.is_initialized():
            ray.init(address=None if ray_address == "local" else ray_address)
        remote = ray.remote(_grid_job)
        pending = {remote.remote(job): job for job in todo}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                pending.pop(ref)
                finish(*ray.get(ref))
    elif workers > 1 and len(todo) > 1:
        with _sigint_ignored():
            pool = ProcessPoolExecutor(max_workers=workers)
        futures = [pool.submit(_grid_job, job) for job in todo]
        try:
            for fut in as_completed(futures):
                finish(*fut.result())
        except BaseException:
            # Every generation is checkpointed atomically, so stopping workers mid-run is safe.
            procs = list(getattr(pool, "_processes", {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for proc in procs:
                proc.terminate()
            raise
        pool.shutdown()
    else:
        for job in todo:
            finish(*_grid_job(job))
    return done
