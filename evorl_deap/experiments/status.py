"""Where a grid stands: which runs are finished, running or left, and how long the rest takes.

A run folder says by itself what state it is in: ``summary.json`` is written last, so a folder
with one is finished; a running run holds ``run.lock`` (the process id and start time of the
process that runs it, removed when it stops), so a folder with a live lock is running and one
with a stale lock (a killed process) or none but a logbook was stopped part way. The estimate
of the time left comes from the runs themselves: seconds per training episode of the finished
runs of the same environment, method and preset (or, for a running run with none finished,
its own pace since it started; the runs of one lockstep group share that time), times the
episodes each unfinished run has left. A run that ends when solved may stop well before its
budget, so for such a grid the estimate is an upper bound.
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
    try:
        rows = fs.read_logbook(folder)
    except (OSError, ValueError, fs.FolderError):
        return 0
    return int(rows[-1].get("episodes", 0)) if rows else 0


@dataclass(frozen=True)
class RunStatus:
    """One run of a grid: its configuration, state and progress."""

    config: RunConfig
    #: ``"finished"``, ``"running"``, ``"stopped"`` (begun, no live process) or ``"left"``.
    state: str
    #: Training episodes done so far (the budget for a finished run).
    episodes: int
    #: Wall seconds of a finished run; for a running one, seconds since its process started.
    seconds: float | None
    #: The training episodes done before :attr:`seconds` began (a resumed run's earlier
    #: sessions; 0 for a run that ran in one go).
    episodes_at_start: int = 0
    #: The running process, ``(host, pid)``: the runs of a lockstep group share it.
    owner: tuple | None = None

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
        return RunStatus(config, "finished", config.budget,
                         None if seconds is None else float(seconds),
                         config.budget - int(trained))
    owner = _lock_owner(folder)
    done = episodes_done(folder)
    if owner is not None:
        return RunStatus(config, "running", done, max(now - owner["started"], 0.0),
                         min(owner["episodes"], done),
                         (owner["host"], owner["pid"]))
    began = (folder / fs.CONFIG).exists() or done > 0
    return RunStatus(config, "stopped" if began else "left", done, None)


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
    pace: dict[tuple, list[float]] = defaultdict(list)
    for r in runs:
        key = (r.config.env_id, r.config.method, r.config.settings_name)
        trained = r.episodes - r.episodes_at_start
        if r.state == "finished" and r.seconds and trained > 0:
            pace[key].append(r.seconds / trained)
    seconds, unestimated = 0.0, 0
    # A running run's own pace: the runs of one process (a lockstep group) share its wall
    # time, so the group's time left is that of its slowest member, counted once.
    by_owner: dict[tuple, float] = {}
    for r in runs:
        if r.state == "finished":
            continue
        key = (r.config.env_id, r.config.method, r.config.settings_name)
        if pace[key]:
            seconds += sum(pace[key]) / len(pace[key]) * r.left
        elif r.state == "running" and r.episodes > r.episodes_at_start and r.seconds:
            own = r.seconds / (r.episodes - r.episodes_at_start) * r.left
            by_owner[r.owner] = max(by_owner.get(r.owner, 0.0), own)
        else:
            unestimated += 1
    return GridStatus(runs, seconds + sum(by_owner.values()), unestimated)
