"""Run one configuration into its run folder, or a whole grid of them.

:func:`run_one` checks everything before it writes anything, prepares the folder (resuming or
replacing a run only when asked), runs the method's family
(:mod:`~evorl_deap.experiments.families`: Evo-RL and EA-only evolve with a checkpoint after
every generation, RL-only trains one learner), and writes ``summary.json``; Ctrl-C leaves a run
that ``resume=True`` finishes with the logbook of an uninterrupted run. :func:`run_grid` runs
many configurations, skipping finished ones, serially, over a process pool or as Ray tasks
(:mod:`~evorl_deap.experiments.parallel`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from functools import partial
from pathlib import Path
from typing import Any

from evorl_deap.evolution import CheckpointError
from evorl_deap.evolution.checkpoint import verify_checkpoint
from evorl_deap.experiments import folder as fs
from evorl_deap.experiments.families import check_runnable, run_evolution, run_rl
from evorl_deap.experiments.lockstep_runs import (
    check_group_size,
    group_checkpoint,
    group_key,
    lockstep_groups,
    run_lockstep,
)
from evorl_deap.experiments.parallel import run_in_pool, run_on_ray
from evorl_deap.experiments.progress import Progress
from evorl_deap.experiments.spec import RunConfig
from evorl_deap.experiments.status import LOCK, check_not_running, episodes_done, run_lock
from evorl_deap.experiments.summary import finished_summary

# Progress stays importable from here, where it began.
__all__ = ["Progress", "run_grid", "run_one"]


#: The files of a run folder a run writes (the report's are claimed as they are written).
_OWN = (fs.CONFIG, fs.LOGBOOK_CSV, fs.LOGBOOK_JSONL, fs.CHECKPOINT, fs.TREE, fs.TREE_RENDER,
        fs.TREE_DOT, fs.TREE_PNG, fs.LEARNED, fs.SUMMARY)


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
    on_progress: Callable[[int], None] | None = None,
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
    :param on_progress: called with the training episodes reached after every generation (and
        RL-only evaluation point), drawn bar or not.
    :raises FolderError: if ``folder`` holds another run, or this one without ``resume``.
    :raises CheckpointError: if the checkpoint to resume from is not this user's.
    :raises KeyboardInterrupt: after the checkpoint is written, on Ctrl-C.
    """
    if resume and force:
        raise ValueError("resume and force exclude each other: resume continues the run in "
                         "the folder, force replaces it; pass one")
    folder = fs.check_output(folder)
    check_runnable(config)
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
                   every=config.generation_cost, report=on_progress)
    episodes_before = episodes_done(folder) if state == "resume" else 0
    start = time.perf_counter()
    try:
        with run_lock(folder):
            if config.family == "rl":
                logbook, best = run_rl(config, folder, state == "resume", bar, trust_checkpoint,
                                       tensorboard)
            else:
                logbook, best = run_evolution(config, folder, state == "resume", bar, workers,
                                              ray_address, trust_checkpoint, tensorboard)
    except BaseException:
        if state == "new":
            fs.discard_new_run(folder, created)
        raise
    finally:
        bar.close()
    fs.write_logbook(folder, logbook)
    summary = finished_summary(config, fs.flatten_logbook(logbook), best,
                               time.perf_counter() - start, episodes_before)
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


def _grid_job(args: tuple, on_progress=None) -> list[tuple[str, str]]:
    config, folder, resume, force, trust = args
    try:
        run_one(config, folder, resume=resume, force=force, progress=False,
                trust_checkpoint=trust,
                on_progress=None if on_progress is None else partial(on_progress, config.name))
    except fs.FolderError as exc:
        return [(config.name, f"skipped: {exc}")]
    return [(config.name, "finished")]


def _group_job(args: tuple, on_done=None, on_progress=None) -> list[tuple[str, str]]:
    configs, root, trust = args
    try:
        return list(run_lockstep(configs, root, trust_checkpoint=trust, on_done=on_done,
                                 on_progress=on_progress).items())
    except fs.FolderError as exc:
        return [(c.name, f"skipped: {exc}") for c in configs]


def _job(args: tuple, on_done=None, on_progress=None) -> list[tuple[str, str]]:
    """One job of the grid: a run (``("run", ...)``) or a lockstep group (``("group", ...)``);
    where the job runs in this process, ``on_done`` hears of a group's members as they finish
    and ``on_progress`` of every run's episodes as it trains; the job returns every status."""
    kind, rest = args
    if kind == "group":
        return _group_job(rest, on_done, on_progress)
    return _grid_job(rest, on_progress)


def run_grid(
    configs: Iterable[RunConfig],
    root: str | Path,
    *,
    workers: int = 1,
    ray_address: str | None = None,
    on_done: Callable[[str, str], None] | None = None,
    trust_checkpoint: bool = False,
    lockstep: bool = True,
    on_progress: Callable[[str, int], None] | None = None,
    group_size: int | None = None,
) -> dict[str, str]:
    """Run every configuration into ``root/<config.name>``; finished runs are skipped and
    unfinished ones resumed from their checkpoints, which are all verified (this user's key)
    before any run starts.

    :param workers: runs side by side in a process pool (each run evaluates serially).
    :param ray_address: run each configuration as a Ray task on this cluster instead.
    :param on_done: called as ``on_done(name, status)`` once per run as it ends (a lockstep
        group's members as each stops: where the group runs in this process, as the member
        does; in a pool or on Ray, within :data:`~evorl_deap.experiments.parallel.POLL_SECONDS`
        of its folder being written).
    :param trust_checkpoint: resume from checkpoints signed with another key.
    :param lockstep: train fresh RL-only runs that share an env with row physics, a learner,
        a preset and a budget together (:mod:`~evorl_deap.experiments.lockstep_runs`; each
        run's results equal running it alone); ``False``: one after another.
    :param group_size: at most this many runs per lockstep group, consecutive in the grid's
        order (default: every run that can share a group, split over the workers); a group
        finishes all its runs together when none is solved early, so ``group_size`` = trials
        per cell finishes the grid a cell at a time. Resume with the same value: groups of
        another size do not find the checkpoints of these.
    :param on_progress: called as ``on_progress(name, episodes)`` with the training episodes
        a run has reached, after each of its generations (RL-only: evaluation points), where
        the grid runs in this process (``workers=1``, no Ray); a pool or Ray grid hears only
        ``on_done``.
    :returns: ``{name: "finished" | "skipped (finished before)" | "skipped: ..."}``.
    :raises CheckpointError: before any run starts, if a checkpoint to resume is not this
        user's (naming the first such file).
    """
    root = fs.check_output(root)
    check_group_size(group_size)
    configs = list(configs)
    finished, todo = _plan(configs, root, trust_checkpoint)
    root.mkdir(parents=True, exist_ok=True)
    done: dict[str, str] = {}

    def finish(name: str, status: str) -> None:
        if name in done:  # a group's member, reported as it stopped
            return
        done[name] = status
        if on_done is not None:
            on_done(name, status)

    for name in finished:
        finish(name, "skipped (finished before)")
    jobs = _jobs(todo, root, workers if ray_address is None else 1, lockstep, configs,
                 group_size)

    def poll() -> list[tuple[str, str]]:
        return _stopped_members(jobs, root, done)

    if ray_address is not None:
        run_on_ray(_job, jobs, finish, ray_address, poll)
    elif workers > 1 and len(jobs) > 1:
        run_in_pool(_job, jobs, finish, workers, poll)
    else:
        for job in jobs:
            for name, status in _job(job, finish, on_progress):
                finish(name, status)
    return done


def _stopped_members(jobs: list[tuple], root: Path, done: dict) -> list[tuple[str, str]]:
    """The members of the lockstep groups in ``jobs`` that are not in ``done`` but whose
    folders are finished: written by their group, which trains on in another process."""
    return [(c.name, "finished") for kind, rest in jobs if kind == "group" for c in rest[0]
            if c.name not in done and fs.is_finished(root / c.name, c)]


def _jobs(todo: list[tuple], root: Path, workers: int, lockstep: bool,
          grid: list[RunConfig], size: int | None = None) -> list[tuple]:
    """The grid's jobs: fresh RL-only runs that can train together as lockstep groups (split
    over the workers), every other run alone.

    A group finishes each member as it stops, so a stopped group may have finished some: the
    groups are first formed as they were before any finished (of the whole ``grid`` in its
    order, finished runs too, runs with a checkpoint of their own left out), and one whose
    checkpoint exists resumes whole."""
    fresh = [job for job in todo if lockstep and not job[2] and group_key(job[0]) is not None]
    alone = [("run", job) for job in todo if job not in fresh]
    trust = todo[0][4] if todo else False
    names = {job[0].name for job in fresh}
    solo = {job[0].name for job in todo} - names
    before = [c for c in grid if c.name not in solo and group_key(c) is not None]
    groups = [g for g in lockstep_groups(before, workers, size)
              if any(c.name in names for c in g) and group_checkpoint(root, g).exists()]
    resumed = {c.name for g in groups for c in g}
    groups += lockstep_groups([j[0] for j in fresh if j[0].name not in resumed], workers, size)
    return [("group", (group, root, trust)) for group in groups] + alone


def _plan(configs: list[RunConfig], root: Path, trust: bool) -> tuple[list[str], list[tuple]]:
    """The names of the finished runs under ``root``, and the jobs of the others (resumed
    from their checkpoints, which are verified here, or started over: :func:`_restart`).

    :raises CheckpointError: naming the first checkpoint that is not this user's.
    """
    finished, todo, refused = [], [], []
    for config in configs:
        folder = root / config.name
        if fs.is_finished(folder, config):
            finished.append(config.name)
            continue
        ckpt = folder / fs.CHECKPOINT
        if ckpt.exists():
            try:
                verify_checkpoint(ckpt, trust=trust)
            except CheckpointError as exc:
                refused.append(str(exc))
        todo.append((config, folder, ckpt.exists(), _restart(folder, config), trust))
    if refused:
        more = f" (and {len(refused) - 1} more)" if len(refused) > 1 else ""
        raise CheckpointError(refused[0] + more)
    return finished, todo
