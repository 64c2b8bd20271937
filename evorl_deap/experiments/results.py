"""Finished runs read back and pooled over trials: the numbers tables and figures share.

A :class:`Cell` pools the trials (seeds) of one (preset, env, method, rewardless share). It
has two final values per trial: the best fitness of the last generation (RL-only: the last
greedy evaluation), as in the paper's tables ("the final rewards after the last evaluation"),
and the **re-scored** value, the run's final best agent on 100 fresh episodes
(:mod:`~evorl_deap.experiments.rescoring`), which the significance tests use. A run folder from
before re-scoring has no re-scored value; its last-generation value stands in, and the cell
counts how many did (:attr:`Cell.rescored_missing`). Its curve is the mean over trials of the
per-generation best, with the standard error of the mean (SEM = sample standard deviation /
sqrt(trials)).
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from evorl_deap.experiments import folder as fs
from evorl_deap.experiments.spec import RunConfig

__all__ = ["Cell", "Run", "load_runs", "pool", "sem"]


@dataclass
class Run:
    """One finished run folder."""

    folder: Path
    config: RunConfig
    summary: dict[str, Any]
    rows: list[dict[str, Any]]


def load_runs(paths: list[str | Path]) -> list[Run]:
    """Every finished run at or below ``paths``; unfinished folders are left out.

    :raises FolderError: if a path does not exist, holds no run, or no run has finished.
    """
    runs = []
    folders = fs.find_runs(paths)
    for f in folders:
        if not fs.is_finished(f):
            continue
        runs.append(Run(f, fs.read_config(f), fs.read_summary(f), fs.read_logbook(f)))
    if not runs:
        raise fs.FolderError(
            f"none of the {len(folders)} run folder(s) found has finished; finish them with "
            f"--resume"
        )
    return runs


def sem(values) -> float:
    """Standard error of the mean (0.0 for a single value)."""
    v = np.asarray(values, dtype=np.float64)
    return float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else 0.0


@dataclass
class Cell:
    """The trials of one (preset, env, method, rewardless share); ``preset`` is the runs'
    settings name (``"paper"``, or ``"paper/zoo"`` for runs with settings of their own)."""

    preset: str
    env_id: str
    method: str
    rewardless: float
    runs: list[Run] = field(default_factory=list)

    @property
    def n(self) -> int:
        return len(self.runs)

    @property
    def finals(self) -> np.ndarray:
        return np.array([r.summary["final_best"] for r in self.runs], dtype=np.float64)

    @property
    def rescored(self) -> np.ndarray:
        """The re-scored final value per trial; a trial without one (a run folder from before
        re-scoring) gives its last-generation value instead."""
        return np.array([r.summary["final_rescored"] if r.summary.get("final_rescored")
                         is not None else r.summary["final_best"] for r in self.runs],
                        dtype=np.float64)

    @property
    def rescored_missing(self) -> int:
        """How many trials have no re-scored value (their last-generation value stands in)."""
        return sum(r.summary.get("final_rescored") is None for r in self.runs)

    @property
    def rescored_mean(self) -> float:
        return float(self.rescored.mean())

    @property
    def rescored_sem(self) -> float:
        return sem(self.rescored)

    @property
    def instinct(self) -> np.ndarray:
        """Final population-average instinct ratio per trial."""
        return np.array([r.summary.get("final_instinct_ratio") or 0.0 for r in self.runs])

    @property
    def best_instinct(self) -> np.ndarray:
        """The final best agent's instinct ratio per trial (in its own maturity)."""
        return np.array([r.summary.get("best_instinct_ratio") or 0.0 for r in self.runs])

    @property
    def mean(self) -> float:
        return float(self.finals.mean())

    @property
    def sem(self) -> float:
        return sem(self.finals)

    @property
    def threshold(self) -> float | None:
        return self.runs[0].summary.get("reward_threshold")

    def curve(self, column: str = "fitness_max") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(episodes, mean, sem)`` over trials, per logbook row of the longest run. A run that
        stopped when solved holds its last value from then on (its final value, as the
        paper's tables take it)."""
        longest = max(self.runs, key=lambda r: len(r.rows))
        length = len(longest.rows)
        values = np.array([[row.get(column) or 0.0 for row in r.rows]
                           + [r.rows[-1].get(column) or 0.0] * (length - len(r.rows))
                           for r in self.runs], dtype=np.float64)
        episodes = np.array([row["episodes"] for row in longest.rows])
        n = values.shape[0]
        spread = values.std(axis=0, ddof=1) / math.sqrt(n) if n > 1 else np.zeros(length)
        return episodes, values.mean(axis=0), spread

    @property
    def trials_solved(self) -> np.ndarray:
        """Per trial, whether it ends solved: its own final value at or above the threshold
        (under the stopping rule, the runs that stopped solved)."""
        return np.array([bool(r.summary.get("solved")) for r in self.runs], dtype=bool)

    @property
    def runs_solved(self) -> int | None:
        """How many trials end solved (:attr:`trials_solved`); ``None`` without a threshold."""
        if self.threshold is None:
            return None
        return int(self.trials_solved.sum())

    @property
    def solved(self) -> bool:
        """The paper's "solved": the mean final value reaches the reward threshold."""
        return self.threshold is not None and self.mean >= self.threshold

    @property
    def solved_at(self) -> int | None:
        """Training episodes at which the mean curve first reaches the threshold (``@N``)."""
        if self.threshold is None:
            return None
        episodes, mean, _ = self.curve()
        hit = np.nonzero(mean >= self.threshold)[0]
        return int(episodes[hit[0]]) if hit.size else None


def pool(runs: list[Run]) -> dict[tuple[str, str, str, float], Cell]:
    """Cells keyed by ``(settings, env_id, method, rewardless)``, trials sorted by seed.

    ``settings`` is the runs' preset, and for runs with settings of their own (a named
    ``variant``, or unnamed settings that differ between runs of one preset) their
    :attr:`~evorl_deap.experiments.RunConfig.settings_name` (``paper/zoo``): such runs form
    cells of their own and meet the preset's cells as one more baseline. Runs whose settings
    are all one unnamed set (a single ``run`` with ``--env-kwargs``) keep the preset's name.

    :raises ValueError: if some runs stop when solved and others train their whole budget:
        their final values mean different things, so they are reported separately.
    """
    stopping = {r.config.stop_when_solved for r in runs}
    if len(stopping) > 1:
        full = sum(not r.config.stop_when_solved for r in runs)
        raise ValueError(f"{len(runs) - full} runs stop when solved and {full} train their "
                         f"whole budget; report the two kinds separately")
    unnamed: dict[str, set[str]] = defaultdict(set)
    for r in runs:
        if not r.config.variant:
            unnamed[r.config.preset].add(r.config.settings_name)
    grouped: dict[tuple, list[Run]] = defaultdict(list)
    for r in runs:
        c = r.config
        split = c.variant or len(unnamed[c.preset]) > 1
        name = c.settings_name if split else c.preset
        grouped[(name, c.env_id, c.method, round(c.rewardless, 6))].append(r)
    return {key: Cell(*key, runs=sorted(members, key=lambda r: r.config.seed))
            for key, members in sorted(grouped.items())}
