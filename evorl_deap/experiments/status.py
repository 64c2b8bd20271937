"""Where a grid stands: which runs are finished, running or left, and how long the rest takes.

A run folder says by itself what state it is in: ``summary.json`` is written last, so a folder
with one is finished; a running run holds ``run.lock`` (the process id and start time of the
process that runs it, removed when it stops), so a folder with a live lock is running and one
with a stale lock (a killed process) or none but a logbook was stopped part way.

The estimate of the time left counts env steps (training and evaluation alike, the logbook's
``steps`` and ``eval_steps``), not episodes: an episode's length changes a hundredfold as a
learner improves or collapses, a step's cost far less. A running run goes by its own pace in
its process (its episodes since the start over the time to its logbook's last write, so a
process paused since, SIGSTOP, does not look slower; the runs of a lockstep group share that
time). Every other unfinished run goes by the runs of its environment, method and preset timed
under the present load, since a step's cost moves with it: those finished since the earliest
running process began (by their summaries' modification times), else the running ones (each
member of a lockstep group with its share of the group's time), else, with nothing running,
every finished run. Their seconds per env step times the run's episodes left at its own recent
steps per episode (its logbook's last quarter; a run not begun: theirs) is its time left (per
episode, where their summaries hold no step counts). A run that ends when solved may stop well
before its budget: for such a grid, an upper bound.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import time
from collections import defaultdict
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from evorl_deap.experiments import folder as fs
from evorl_deap.experiments.spec import RunConfig

__all__ = ["LOCK", "CellStatus", "GridStatus", "RunStatus", "check_not_running",
           "episodes_done", "format_seconds", "grid_status", "run_lock"]

#: The file a running run holds in its folder.
LOCK = "run.lock"
#: Run states, in the order reports list them.
STATES = ("finished", "running", "stopped", "left")


@contextlib.contextmanager
def run_lock(folder: str | os.PathLike) -> Iterator[None]:
    """Hold ``folder/run.lock`` while the block runs (the lock says who runs it, since when,
    and how far the run was then); the lock goes when the block ends, however it ends.

    :raises FolderError: if a live process holds the lock already (two processes must never
        write one run folder).
    """
    folder = Path(folder)
    check_not_running(folder)
    path = folder / LOCK
    fs.write_json(path, {"pid": os.getpid(), "host": socket.gethostname(),
                         "started": time.time(), "episodes": episodes_done(folder)})
    try:
        yield
    finally:
        path.unlink(missing_ok=True)


def check_not_running(folder: str | os.PathLike) -> None:
    """Raise :class:`~evorl_deap.experiments.folder.FolderError` if a live process runs the
    run in ``folder`` (a stale lock of a killed process does not count)."""
    owner = _lock_owner(Path(folder))
    if owner is not None:
        raise fs.FolderError(
            f"{folder} is being run by process {owner['pid']} on {owner['host']}; wait for it "
            f"or stop it"
        )


def _lock_owner(folder: Path) -> dict | None:
    """The lock's content if a live process on this host holds it, else ``None``."""
    try:
        data = json.loads((folder / LOCK).read_text())
        owner = {"pid": int(data["pid"]), "host": str(data["host"]),
                 "started": float(data["started"]), "episodes": int(data.get("episodes", 0))}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    if owner["host"] != socket.gethostname():
        return owner  # another machine's process: it cannot be checked from here
    if owner["pid"] == os.getpid():
        return None  # this process's own lock, left by a run that raised before cleaning up
    try:
        os.kill(owner["pid"], 0)
    except ProcessLookupError:
        return None
    except PermissionError:
        pass  # alive, owned by another user
    return owner


def episodes_done(folder: str | os.PathLike) -> int:
    """Training episodes the logbook in ``folder`` has reached (0 without one)."""
    return _progress(Path(folder))[0]


def _steps(record: dict) -> int | None:
    """Env steps a logbook row or summary counts, training and evaluation (``None`` if it
    does not say)."""
    try:
        return int(record["steps"]) + int(record.get("eval_steps") or 0)
    except (KeyError, TypeError, ValueError):
        return None


def _progress(folder: Path) -> tuple[int, float | None]:
    """``(episodes, steps per episode)`` of the logbook in ``folder``: the training episodes
    it has reached and its env steps per training episode over its last quarter (``None``
    where it cannot say); ``(0, None)`` without a logbook."""
    try:
        rows = fs.read_logbook(folder)
    except (OSError, ValueError, fs.FolderError):
        return 0, None
    if not rows:
        return 0, None
    last = rows[-1]
    first = rows[min(len(rows) * 3 // 4, len(rows) - 2)] if len(rows) > 1 else {}
    episodes = int(last.get("episodes", 0))
    start, end = _steps(first) if first else 0, _steps(last)
    span = episodes - int(first.get("episodes", 0))
    rate = (end - start) / span if start is not None and end is not None and span > 0 else None
    return episodes, rate


def _modified(path: Path) -> float | None:
    """When ``path`` was last written (``None``: there is no such file)."""
    try:
        return path.stat().st_mtime
    except OSError:
        return None


@dataclass(frozen=True)
class RunStatus:
    """One run of a grid: its configuration, state and progress."""

    config: RunConfig
    #: ``"finished"``, ``"running"``, ``"stopped"`` (begun, no live process) or ``"left"``.
    state: str
    #: Training episodes done so far (the budget for a finished run).
    episodes: int
    #: Wall seconds of a finished run; for a running one, seconds from its process's start to
    #: its logbook's last write (when :attr:`episodes` was counted).
    seconds: float | None
    #: The training episodes done before :attr:`seconds` began (a resumed run's earlier
    #: sessions; 0 for a run that ran in one go).
    episodes_at_start: int = 0
    #: The running process, ``(host, pid)``: the runs of a lockstep group share it.
    owner: tuple | None = None
    #: Env steps (training and evaluation) per training episode: a finished run's over its
    #: whole run, an unfinished one's lately, over its logbook's last quarter (``None``:
    #: unknown).
    steps_per_episode: float | None = None
    #: When a finished run wrote its summary (``None``: unknown, or not finished).
    ended: float | None = None
    #: When a running run's process began (``None``: not running).
    started: float | None = None

    @property
    def left(self) -> int:
        """Training episodes still to run."""
        return 0 if self.state == "finished" else max(self.config.budget - self.episodes, 0)


def _run_status(config: RunConfig, folder: Path, now: float) -> RunStatus:
    if fs.is_finished(folder, config):
        try:
            summary = fs.read_summary(folder)
        except fs.FolderError:
            summary = {}
        seconds = summary.get("wall_seconds")
        # A resumed run's wall time covers its last session only: so many episodes.
        trained = summary.get("session_episodes", config.budget)
        steps, episodes = _steps(summary), summary.get("episodes")
        per_episode = steps / episodes if steps is not None and episodes else None
        return RunStatus(config, "finished", config.budget,
                         None if seconds is None else float(seconds),
                         config.budget - int(trained), steps_per_episode=per_episode,
                         ended=_modified(folder / fs.SUMMARY))
    owner = _lock_owner(folder)
    done, per_episode = _progress(folder)
    if owner is not None:
        # Its progress as the logbook last counted it, over the time until that write: a
        # process paused since (SIGSTOP) or between writes does not slow its pace. (The
        # JSONL logbook: a compact export's packed copy is never a running run's.)
        counted = min(now, _modified(folder / fs.LOGBOOK_JSONL) or now)
        if counted <= owner["started"]:
            counted = now
        return RunStatus(config, "running", done, max(counted - owner["started"], 0.0),
                         min(owner["episodes"], done),
                         (owner["host"], owner["pid"]), per_episode, started=owner["started"])
    began = (folder / fs.CONFIG).exists() or done > 0
    return RunStatus(config, "stopped" if began else "left", done, None,
                     steps_per_episode=per_episode)


@dataclass(frozen=True)
class CellStatus:
    """The runs of one table cell (environment, method, rewardless share, settings name:
    the preset, or ``preset/variant`` for runs with settings of their own)."""

    env_id: str
    method: str
    rewardless: float
    preset: str
    runs: tuple[RunStatus, ...]

    def count(self, state: str) -> int:
        return sum(r.state == state for r in self.runs)

    @property
    def state(self) -> str:
        """``"finished"`` when every run is, ``"left"`` when none has begun, else the state of
        its most advanced unfinished run (``"running"`` before ``"stopped"``)."""
        states = {r.state for r in self.runs}
        if states == {"finished"}:
            return "finished"
        if states == {"left"}:
            return "left"
        return "running" if "running" in states else "stopped"


@dataclass(frozen=True)
class GridStatus:
    """Every run of a grid, its cells and the estimated wall time left."""

    runs: tuple[RunStatus, ...]
    #: Estimated seconds left on one worker (``None`` for runs no estimate covers).
    seconds_left: float
    #: Unfinished runs without an estimate (no finished or running run of their kind yet).
    unestimated: int

    @property
    def cells(self) -> list[CellStatus]:
        groups: dict[tuple, list[RunStatus]] = defaultdict(list)
        for r in self.runs:
            c = r.config
            groups[(c.env_id, c.method, c.rewardless, c.settings_name)].append(r)
        return [CellStatus(*key, runs=tuple(rs)) for key, rs in groups.items()]

    def count(self, state: str) -> int:
        return sum(r.state == state for r in self.runs)

    def eta(self, workers: int = 1) -> float:
        """Seconds left with ``workers`` runs side by side (a lower bound if some runs are
        :attr:`unestimated`)."""
        return self.seconds_left / max(int(workers), 1)

    def lines(self, workers: int = 1) -> list[str]:
        """The status as text: one line per cell, then the totals."""
        out = [f"{'cell':<46} {'finished':>8} {'running':>7} {'stopped':>7} {'left':>5}"]
        for cell in self.cells:
            name = f"{cell.env_id} {cell.method} {cell.rewardless:.0%} {cell.preset}"
            out.append(f"{name:<46} {cell.count('finished'):>8} {cell.count('running'):>7} "
                       f"{cell.count('stopped'):>7} {cell.count('left'):>5}")
        cells = self.cells
        done = sum(c.state == "finished" for c in cells)
        out.append(f"{len(self.runs)} runs in {len(cells)} cells: {done} cells finished; runs "
                   + ", ".join(f"{self.count(s)} {s}" for s in STATES))
        left = len(self.runs) - self.count("finished")
        if left and self.unestimated == left:
            out.append(f"estimated time left: unknown until a run of each kind has finished or "
                       f"is running ({self.unestimated} runs have no estimate yet)")
        elif left:
            eta = format_seconds(self.eta(workers))
            more = (f" (at least: {self.unestimated} runs have no estimate yet)"
                    if self.unestimated else "")
            out.append(f"estimated time left on {workers} worker(s): {eta}{more}")
        return out


def format_seconds(seconds: float) -> str:
    """``3h 05m``, ``12m 40s`` or ``9s``."""
    s = int(round(seconds))
    if s >= 3600:
        return f"{s // 3600}h {s % 3600 // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m {s % 60:02d}s"
    return f"{s}s"


def grid_status(configs: Iterable[RunConfig], root: str | os.PathLike,
                now: float | None = None) -> GridStatus:
    """The state of every run of ``configs`` under ``root/<config.name>`` (as ``reproduce``
    lays them out), read from the run folders alone; nothing is written."""
    root = Path(root)
    now = time.time() if now is None else now
    runs = tuple(_run_status(c, root / c.name, now) for c in configs)
    paces = _paces(runs)
    seconds, unestimated = 0.0, 0
    # A running run's own pace: the runs of one process (a lockstep group) share its wall
    # time, so the group's time left is that of its slowest member, counted once.
    by_owner: dict[tuple, float] = {}
    for r in runs:
        if r.state == "finished":
            continue
        pace = paces.get(_kind(r))
        if r.state == "running" and r.episodes > r.episodes_at_start and r.seconds:
            own = r.seconds / (r.episodes - r.episodes_at_start) * r.left
            by_owner[r.owner] = max(by_owner.get(r.owner, 0.0), own)
        elif pace is not None and pace.known:
            seconds += pace.seconds_left(r)
        else:
            unestimated += 1
    return GridStatus(runs, seconds + sum(by_owner.values()), unestimated)


def _paces(runs: tuple[RunStatus, ...]) -> dict[tuple, _Pace]:
    """Each kind's pace under the present load, where one can be read: the runs that finished
    since the earliest running process began, else the running runs, else every finished run
    (a load that ended: a grid with nothing running goes by its history)."""
    starts = [r.started for r in runs if r.state == "running" and r.started is not None]
    began = min(starts) if starts else None
    paces: dict[tuple, _Pace] = {}
    for key, group in _kinds(runs).items():
        finished = [r for r in group if r.state == "finished"]
        present = [r for r in finished if began is not None and r.ended is not None
                   and r.ended >= began]
        for pace in (_Pace.finished(present),
                     _Pace.running([r for r in group if r.state == "running"]),
                     _Pace.finished(finished)):
            if pace.known:
                paces[key] = pace
                break
    return paces


def _kind(run: RunStatus) -> tuple[str, str, str]:
    return run.config.env_id, run.config.method, run.config.settings_name


def _kinds(runs: Iterable[RunStatus]) -> dict[tuple, list[RunStatus]]:
    groups: dict[tuple, list[RunStatus]] = defaultdict(list)
    for r in runs:
        groups[_kind(r)].append(r)
    return groups


def _trained(run: RunStatus) -> int:
    """The episodes its :attr:`RunStatus.seconds` cover."""
    return run.episodes - run.episodes_at_start


class _Pace:
    """Runs of one kind as a pace: seconds per env step and env steps per episode where their
    step counts are known, else seconds per episode; ``timed`` holds ``(seconds, episodes,
    steps per episode)`` per run."""

    @classmethod
    def finished(cls, runs: list[RunStatus]) -> _Pace:
        """Finished runs: a lockstep member's summary already holds its share of the time."""
        return cls([(r.seconds, _trained(r), r.steps_per_episode) for r in runs
                    if r.seconds and _trained(r) > 0])

    @classmethod
    def running(cls, runs: list[RunStatus]) -> _Pace:
        """Running runs: the members of one process share its time, each in proportion to
        the episodes it trained in it."""
        by_owner: dict[tuple, list[RunStatus]] = defaultdict(list)
        for r in runs:
            if r.seconds and _trained(r) > 0:
                by_owner[r.owner].append(r)
        timed = []
        for members in by_owner.values():
            wall = max(r.seconds for r in members)
            total = sum(_trained(r) for r in members)
            timed += [(wall * _trained(r) / total, _trained(r), r.steps_per_episode)
                      for r in members]
        return cls(timed)

    def __init__(self, timed: list[tuple[float, int, float | None]]) -> None:
        self.known = bool(timed)
        self.per_episode = (sum(t for t, _, _ in timed) / sum(e for _, e, _ in timed)
                            if timed else 0.0)
        counted = [(t, e * rate) for t, e, rate in timed if rate]
        steps = sum(s for _, s in counted)
        self.per_step = sum(t for t, _ in counted) / steps if counted and steps else None
        self.steps_per_episode = (steps / sum(e for _, e, rate in timed if rate)
                                  if self.per_step is not None else None)

    def seconds_left(self, run: RunStatus) -> float:
        if self.per_step is None:
            return self.per_episode * run.left
        rate = run.steps_per_episode or self.steps_per_episode
        return self.per_step * rate * run.left
