"""A grid's RL-only runs in lockstep: the runs of one env and learner trained together.

:func:`~evorl_deap.experiments.run_grid` hands every group of fresh RL-only runs that share an
environment with row physics, a learner, a preset, a budget and the evaluation settings to
:func:`run_lockstep`, which trains them as one :func:`~evorl_deap.rl_only_lockstep` (a member
per run; each run's results equal running it alone) and then writes each run's folder as
:func:`~evorl_deap.experiments.run_one` would: its configuration, logbook, learned state,
re-scored final policy and summary, each run as soon as it stops (solved, or its budget
trained), so a group that is stopped, or whose folders are lost, keeps the runs it finished.
A summary's ``wall_seconds`` is the run's share of the group's time until it stopped (that
time over the group's members) in the sitting that finished it, and its ``session_episodes``
the episodes it trained in that sitting, as for a resumed run alone; ``lockstep_members`` and
``lockstep_wall_seconds`` say how it was run.

The group checkpoints into its first member's folder (``lockstep-<digest of the members'
names>.pkl``), once per generation's worth of training episodes as a single RL-only run does,
so an interrupted grid resumes the group where it stopped (the members it finished
included: :func:`~evorl_deap.experiments.run_grid` forms the group as it was); while it runs,
each member's logbook is rewritten at the same pace (``reproduce --status`` reads it). The
checkpoint goes once every member's folder is finished.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import time
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path

from evorl_deap.envs import BATCHED_ENV_IDS
from evorl_deap.evolution import PRESETS, rl_only_lockstep
from evorl_deap.experiments import folder as fs
from evorl_deap.experiments.families import check_runnable, resolved_config, rl_final
from evorl_deap.experiments.progress import Progress
from evorl_deap.experiments.spec import RunConfig
from evorl_deap.experiments.status import LOCK, check_not_running, episodes_done, run_lock
from evorl_deap.experiments.summary import finished_summary

__all__ = ["check_group_size", "group_checkpoint", "group_key", "lockstep_groups",
           "run_lockstep"]

#: Learners that run in lockstep (those with a stacked form).
LOCKSTEP_METHODS = ("q", "dqn", "ppo")
#: The files of a member's folder the group writes.
_OWN = (fs.CONFIG, fs.LOGBOOK_CSV, fs.LOGBOOK_JSONL, fs.LEARNED, fs.SUMMARY)


def group_key(config: RunConfig) -> tuple | None:
    """What runs must share to train in one lockstep, or ``None`` if ``config`` cannot (not
    RL-only, an env without row physics, gym keyword arguments)."""
    if config.method not in LOCKSTEP_METHODS or config.env_id not in BATCHED_ENV_IDS \
            or config.env_kwargs:
        return None
    bins = tuple(config.bins) if isinstance(config.bins, (list, tuple)) else config.bins
    return (config.env_id, config.method, config.preset, config.budget, config.eval_episodes,
            config.eval_every, config.generation_cost, bins,
            json.dumps(config.learner_kwargs, sort_keys=True), config.stop_when_solved)


def check_group_size(size) -> None:
    """Raise ``ValueError`` unless ``size`` is ``None`` or an integer >= 1."""
    if size is not None and (isinstance(size, bool) or not isinstance(size, int) or size < 1):
        raise ValueError(f"group_size must be a positive integer or None; got {size!r}")


def lockstep_groups(configs: Sequence[RunConfig], workers: int = 1,
                    size: int | None = None) -> list[list[RunConfig]]:
    """``configs`` (all with a :func:`group_key`) in groups that share a key, in order: each
    group split into ``workers`` nearly equal parts (so a pool keeps every worker busy), or,
    with ``size``, into consecutive parts of at most ``size`` runs (a grid's cells are
    consecutive, so ``size`` = trials trains one cell at a time and finishes it whole).

    :raises ValueError: for a config without a group key, or a ``size`` below 1.
    """
    check_group_size(size)
    by_key: dict[tuple, list[RunConfig]] = {}
    for config in configs:
        key = group_key(config)
        if key is None:
            raise ValueError(f"{config.name} cannot run in lockstep (RL-only q/dqn/ppo on "
                             f"{BATCHED_ENV_IDS} without env_kwargs)")
        by_key.setdefault(key, []).append(config)
    out = []
    for members in by_key.values():
        if size is not None:
            out += [members[i:i + size] for i in range(0, len(members), size)]
            continue
        parts = max(1, min(int(workers), len(members)))
        out += [members[i::parts] for i in range(parts)]
    return out


def _interrupted(folder: Path, config: RunConfig) -> bool:
    """The folder holds this run, unfinished, as an interrupted group leaves it (its progress
    is in the group's checkpoint, its files are overwritten as the group goes on)."""
    if not (folder / fs.CONFIG).exists() or (folder / fs.SUMMARY).exists():
        return False
    try:
        return fs.read_config(folder) == config
    except fs.FolderError:
        return False


def group_checkpoint(root: str | Path, configs: Sequence[RunConfig]) -> Path:
    """Where the group of ``configs`` checkpoints: its first member's folder, under a name
    that says which members it holds."""
    digest = hashlib.sha256("\n".join(c.name for c in configs).encode()).hexdigest()[:16]
    return Path(root) / configs[0].name / f"lockstep-{digest}.pkl"


def run_lockstep(configs: Sequence[RunConfig], root: str | Path, *,
                 trust_checkpoint: bool = False,
                 on_done: Callable[[str, str], None] | None = None,
                 on_progress: Callable[[str, int], None] | None = None) -> dict[str, str]:
    """Train ``configs`` (one :func:`group_key`, distinct runs) together into
    ``root/<config.name>``; resume the group from its checkpoint if it has one.

    :param on_done: called as ``on_done(name, "finished")`` as each member's folder is
        written, while the others train on (a grid's progress bar counts it then).
    :param on_progress: called as ``on_progress(name, episodes)`` as each member reaches an
        evaluation point.
    :returns: ``{name: "finished"}`` for every member this call finished (not for those an
        earlier call of the group finished).
    :raises ValueError: if the runs do not share a group key.
    :raises FolderError: if a member's folder holds another run, or a finished one that the
        group's checkpoint does not hold stopped, or is run by another process.
    """
    configs = list(configs)
    keys = {group_key(c) for c in configs}
    if len(keys) != 1 or None in keys:
        raise ValueError("run_lockstep needs RL-only runs that share env, learner, preset, "
                         "budget, evaluation settings and stopping rule")
    root = fs.check_output(root)
    check_runnable(configs[0])
    folders = [root / c.name for c in configs]
    ckpt = group_checkpoint(root, configs)
    # Members the group finished before it was stopped: its checkpoint holds them stopped.
    done = [ckpt.exists() and fs.is_finished(f, c) for c, f in zip(configs, folders)]
    live = [(c, f) for c, f, d in zip(configs, folders, done) if not d]
    for config, folder in live:
        check_not_running(folder)
        if not _interrupted(folder, config):
            fs.prepare_folder(folder, config, resume=False, force=False)
        fs.claim(folder, *_OWN, LOCK)
    fs.claim(folders[0], ckpt.name)
    first = configs[0]
    bars = [Progress(c.budget, c.name, enabled=False, folder=f, every=c.generation_cost,
                     report=None if on_progress is None else partial(on_progress, c.name))
            for c, f in zip(configs, folders)]
    # A resumed group's time is this sitting's, so its summaries count this sitting's
    # episodes: each member's from where its logbook stood, as a resumed run alone does.
    before = [episodes_done(f) if ckpt.exists() else 0 for f in folders]
    start = time.perf_counter()

    def finish(m: int, state, logbook) -> None:
        config, folder = configs[m], folders[m]
        if fs.is_finished(folder, config):  # kept by an earlier sitting of this group
            return
        wall = time.perf_counter() - start
        best = rl_final(config, folder, state, logbook)
        fs.write_logbook(folder, logbook)
        summary = finished_summary(config, fs.flatten_logbook(logbook), best,
                                   wall / len(configs), before[m])
        summary.update(lockstep_members=len(configs), lockstep_wall_seconds=round(wall, 3))
        fs.write_json(folder / fs.SUMMARY, summary)
        if on_done is not None:
            on_done(config.name, "finished")

    with contextlib.ExitStack() as stack:
        for config, folder in live:
            stack.enter_context(run_lock(folder))
            fs.write_json(folder / fs.CONFIG, resolved_config(config))
        results = rl_only_lockstep(
            first.env_id, first.learner, [(c.rewardless, c.seed) for c in configs],
            first.budget, eval_every=first.eval_every, eval_episodes=first.eval_episodes,
            exploration=PRESETS[first.preset].exploration, bins=first.bins,
            learner_kwargs=dict(first.learner_kwargs) or None,
            stop_when_solved=first.stop_when_solved, checkpoint=ckpt,
            checkpoint_every=max(first.generation_cost // first.eval_every, 1),
            resume=ckpt.exists(), trust_checkpoint=trust_checkpoint,
            on_eval=lambda m, point, logbook: bars[m].on_eval(point, logbook),
            on_finish=finish,
        )
        for m, (state, logbook) in enumerate(results):
            finish(m, state, logbook)
    ckpt.unlink(missing_ok=True)
    return {c.name: "finished" for c, _ in live}
