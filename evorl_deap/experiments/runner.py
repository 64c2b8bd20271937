"""Run one configuration into its run folder, or a whole grid of them.

:func:`run_one` dispatches on the method: Evo-RL (``eq``, ``edqn``, ``eppo``) and EA-only
(``ea``) run through :func:`~evorl_deap.make_toolbox` and :func:`~evorl_deap.evolve` with a
checkpoint after every generation, so Ctrl-C leaves a run that ``resume=True`` finishes with
the logbook of an uninterrupted run; RL-only (``q``, ``dqn``, ``ppo``) runs through
:func:`~evorl_deap.rl_only`, evaluated every 10 training episodes and checkpointed once per
generation's worth of episodes, resumed the same way. Each finished run's final agent is
re-scored on fresh episodes (:mod:`~evorl_deap.experiments.rescoring`) into ``summary.json``.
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
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from evorl_deap.bt import compile_bt, make_pset
from evorl_deap.envs import env_spec, gym_kwargs_for, make_env
from evorl_deap.evolution import (
    PRESETS,
    CheckpointError,
    SilentInstinct,
    WorkerError,
    evolve,
    make_toolbox,
    rl_only,
)
from evorl_deap.evolution.checkpoint import verify_checkpoint
from evorl_deap.evolution.tensorboard_log import TensorBoardLog
from evorl_deap.evolution.toolbox import resolve_learner
from evorl_deap.experiments import folder as fs
from evorl_deap.experiments.rescoring import live_learner, rescore, rescore_seed
from evorl_deap.experiments.spec import RunConfig
from evorl_deap.experiments.status import LOCK, check_not_running, episodes_done, run_lock
from evorl_deap.learners import save_state

__all__ = ["Progress", "run_grid", "run_one"]


class Progress:
    """A tqdm bar over training episodes and one printed line per generation.

    :param total: the run's budget in training episodes.
    :param label: the bar's title (the run's name).
    :param enabled: ``False`` prints and draws nothing (grid workers, tests).
    :param folder: the run folder, whose logbook files are rewritten after every generation.
    :param every: RL-only: training episodes between printed lines and logbook writes (its
        evaluations come every 10 episodes; the logbook is rewritten at this coarser pace).
    """

    def __init__(self, total: int, label: str, enabled: bool = True, folder: Path | None = None,
                 every: int = 1):
        self.enabled = enabled
        self.folder = folder
        self.total = total
        self.every = max(int(every), 1)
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
        """``rl_only``'s hook: every ``every`` training episodes (and at the end) write the
        logbook so far and print a line; move the bar."""
        row = logbook[-1]
        self.advance(int(row["episodes"]))
        if row["episodes"] % self.every and row["episodes"] < self.total:
            return
        if self.folder is not None:
            fs.write_logbook(self.folder, logbook)
        self.line(
            f"eval {point:>4d}  episodes {row['episodes']:>8,d}  steps {row['steps']:>10,d}  "
            f"greedy return {logbook.chapters['fitness'][-1]['max']:>9.2f}"
        )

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
        "eval_every": config.eval_every,
        "preset_params": dataclasses.asdict(PRESETS[config.preset]),
        "evorl_deap": __version__,
    }
    if toolbox is not None:
        s = toolbox.settings
        data["preset_params"] = dataclasses.asdict(s.params)
        data["learner"] = repr(s.learner)
    return data


def _env_kwargs(config: RunConfig) -> dict[str, Any]:
    """What ``make_env`` / ``maturity`` need to recreate the run's environment: its ``bins``
    and gym keyword arguments, with the default episode cap where the env has none."""
    return {"bins": config.bins, **gym_kwargs_for(config.env_id, dict(config.env_kwargs))}


def _check_runnable(config: RunConfig) -> None:
    """Build what the run needs from its environment (the primitive set, the learner) and
    discard it, so a configuration that cannot run fails before its folder is touched.

    :raises ValueError: or ``TypeError``, e.g. a tabular learner on continuous actions.
    """
    env = make_env(config.env_id, **_env_kwargs(config))
    try:
        if config.family != "rl":
            make_pset(env)
        if config.learner is not None:
            cfg = resolve_learner(config.learner, PRESETS[config.preset].exploration,
                                  config.learner_kwargs)
            cfg.build(env.observation_space, env.action_space, seed=0, binning=env.binning,
                      env_id=config.env_id)
    finally:
        env.close()


#: The files of a run folder a run writes (the report's are claimed as they are written).
_OWN = (fs.CONFIG, fs.LOGBOOK_CSV, fs.LOGBOOK_JSONL, fs.CHECKPOINT, fs.TREE, fs.TREE_RENDER,
        fs.TREE_DOT, fs.TREE_PNG, fs.LEARNED, fs.SUMMARY)


def _evolve(config: RunConfig, folder: Path, resume: bool, progress: Progress, workers: int,
            ray_address: str | None, trust: bool = False, tensorboard=None):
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
            checkpoint=folder / fs.CHECKPOINT, resume=resume, trust_checkpoint=trust,
            on_generation=progress.on_generation, tensorboard=tensorboard,
        )
    best = hof[0]
    (folder / fs.TREE).write_text(str(best) + "\n")
    from evorl_deap.bt import render

    (folder / fs.TREE_RENDER).write_text(render(best, toolbox.pset) + "\n")
    (folder / fs.TREE_DOT).write_text(render(best, toolbox.pset, fmt="dot") + "\n")
    fs.write_tree_picture(folder, best, toolbox.pset)
    if best.learned is not None:
        save_state(folder / fs.LEARNED, best.learned)
    stats = dict(best.stats or {})
    env_kwargs = _env_kwargs(config)
    rescored = rescore(
        config.env_id, compile_bt(best, toolbox.pset),
        live_learner(toolbox.settings.learner, config.env_id, best.learned, **env_kwargs),
        seed=rescore_seed(config.seed), default_action=toolbox.pset.bt_spec.default_action,
        **env_kwargs,
    )
    return logbook, {
        "best_fitness": float(best.fitness.values[0]),
        "best_tree": str(best),
        "best_instinct_ratio": float(stats.get("instinct_ratio", 0.0)),
        "best_size": len(best),
        **rescored,
    }


def _rl(config: RunConfig, folder: Path, resume: bool, progress: Progress, trust: bool = False,
        tensorboard=None):
    fs.write_json(folder / fs.CONFIG, _resolved(config))
    # A checkpoint (the learner with its replay buffer) per generation's worth of episodes,
    # not per evaluation: evaluations come every 10 episodes.
    per_checkpoint = max(config.generation_cost // config.eval_every, 1)
    on_eval = progress.on_eval
    board = None
    if tensorboard is not None:
        board = TensorBoardLog(tensorboard)

        def on_eval(point, logbook):
            board(point, None, logbook)
            progress.on_eval(point, logbook)

    try:
        state, logbook = rl_only(
            config.env_id, config.learner, config.budget, config.rewardless, config.seed,
            eval_every=config.eval_every, eval_episodes=config.eval_episodes,
            exploration=PRESETS[config.preset].exploration, checkpoint=folder / fs.CHECKPOINT,
            checkpoint_every=per_checkpoint, resume=resume, trust_checkpoint=trust,
            on_eval=on_eval, **config.toolbox_kwargs,
        )
    finally:
        if board is not None:
            board.close()
    save_state(folder / fs.LEARNED, state)
    last = logbook.chapters["fitness"][-1]["max"]
    learner = resolve_learner(config.learner, PRESETS[config.preset].exploration,
                              config.learner_kwargs)
    env_kwargs = _env_kwargs(config)
    rescored = rescore(config.env_id, SilentInstinct(),
                       live_learner(learner, config.env_id, state, **env_kwargs),
                       seed=rescore_seed(config.seed), **env_kwargs)
    return logbook, {"best_fitness": float(last), "best_tree": None,
                     "best_instinct_ratio": 0.0, "best_size": 0, **rescored}


def run_one(
    config: RunConfig,
    folder: str | Path,
    *,
    resume: bool = False,
    force: bool = False,
    workers: int = 1,
    ray_address: str | None = None,
    progress: bool = True,
    trust_checkpoint: bool = False,
    tensorboard: str | Path | None = None,
) -> dict[str, Any]:
    """Run ``config`` into ``folder`` and return its summary (also ``summary.json``).

    Everything is checked before anything is written: the folder can be written, the
    configuration can run, and (``resume``) the checkpoint is this user's. A run that fails
    before its first checkpoint removes what it wrote, so the same command can run again.

    :param resume: continue an unfinished run in ``folder`` (a finished one is returned as is);
        refused if the run has no checkpoint.
    :param force: replace the run ``folder`` holds (only the files it wrote are removed).
    :param trust_checkpoint: resume from a checkpoint signed with another key.
    :param workers: processes for the generation's evaluations (1: serial).
    :param ray_address: evaluate on this Ray cluster instead (``"local"``: start one here).
    :param progress: draw a progress bar and print one line per generation.
    :param tensorboard: also write each generation's statistics as TensorBoard events into
        this folder (per evaluation point for RL-only; needs the ``tensorboard`` extra).
    :raises FolderError: if ``folder`` holds another run, or this one without ``resume``.
    :raises CheckpointError: if the checkpoint to resume from is not this user's.
    :raises KeyboardInterrupt: after the checkpoint is written, on Ctrl-C.
    """
    if resume and force:
        raise ValueError("resume and force exclude each other: resume continues the run in "
                         "the folder, force replaces it; pass one")
    folder = fs.check_output(folder)
    _check_runnable(config)
    check_not_running(folder)
    created = not folder.exists()
    if resume and fs.is_finished(folder, config):
        return fs.read_summary(folder)
    if resume and (folder / fs.CHECKPOINT).exists():
        verify_checkpoint(folder / fs.CHECKPOINT, trust=trust_checkpoint)
    state = fs.prepare_folder(folder, config, resume=resume, force=force)
    if state == "done":
        return fs.read_summary(folder)
    fs.claim(folder, *_OWN, LOCK)
    bar = Progress(config.budget, config.name, enabled=progress, folder=folder,
                   every=config.generation_cost)
    episodes_before = episodes_done(folder) if state == "resume" else 0
    start = time.perf_counter()
    try:
        with run_lock(folder):
            if config.family == "rl":
                logbook, best = _rl(config, folder, state == "resume", bar, trust_checkpoint,
                                    tensorboard)
            else:
                logbook, best = _evolve(config, folder, state == "resume", bar, workers,
                                        ray_address, trust_checkpoint, tensorboard)
    except BaseException:
        if state == "new":
            fs.discard_new_run(folder, created)
        raise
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
        "session_episodes": int(last["episodes"]) - episodes_before,
        **best,
    }
    fs.write_json(folder / fs.SUMMARY, summary)
    return summary


def _restart(folder: Path, config: RunConfig) -> bool:
    """A folder of this run without a checkpoint stopped before its first generation was
    kept: nothing of it is worth keeping, so the grid starts it over (its own files only)."""
    if (folder / fs.CHECKPOINT).exists() or not (folder / fs.CONFIG).exists():
        return False
    try:
        return fs.read_config(folder) == config
    except fs.FolderError:
        return False


def _grid_job(args: tuple) -> tuple[str, str]:
    config, folder, resume, force, trust = args
    try:
        run_one(config, folder, resume=resume, force=force, progress=False,
                trust_checkpoint=trust)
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
    trust_checkpoint: bool = False,
) -> dict[str, str]:
    """Run every configuration into ``root/<config.name>``; finished runs are skipped and
    unfinished ones resumed from their checkpoints, which are all verified (this user's key)
    before any run starts.

    :param workers: runs side by side in a process pool (each run evaluates serially).
    :param ray_address: run each configuration as a Ray task on this cluster instead.
    :param on_done: called as ``on_done(name, status)`` as each run ends.
    :param trust_checkpoint: resume from checkpoints signed with another key.
    :returns: ``{name: "finished" | "skipped (finished before)" | "skipped: ..."}``.
    :raises CheckpointError: before any run starts, if a checkpoint to resume is not this
        user's (naming the first such file).
    """
    root = fs.check_output(root)
    configs = list(configs)
    finished, todo, refused = [], [], []
    for config in configs:
        folder = root / config.name
        if fs.is_finished(folder, config):
            finished.append(config.name)
            continue
        ckpt = folder / fs.CHECKPOINT
        if ckpt.exists():
            try:
                verify_checkpoint(ckpt, trust=trust_checkpoint)
            except CheckpointError as exc:
                refused.append(str(exc))
        todo.append((config, folder, ckpt.exists(), _restart(folder, config),
                     trust_checkpoint))
    if refused:
        more = f" (and {len(refused) - 1} more)" if len(refused) > 1 else ""
        raise CheckpointError(refused[0] + more)
    root.mkdir(parents=True, exist_ok=True)
    done: dict[str, str] = {}
    for name in finished:
        done[name] = "skipped (finished before)"
        if on_done is not None:
            on_done(name, done[name])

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
            try:
                for fut in as_completed(futures):
                    finish(*fut.result())
            except BrokenProcessPool as exc:
                raise WorkerError(
                    f"a grid worker process died ({exc}); finished runs are kept and the "
                    f"others resume from their checkpoints: run the same command again"
                ) from None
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
