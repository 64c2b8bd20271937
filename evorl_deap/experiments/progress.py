"""A run's progress on the terminal and on disk: a bar over training episodes, one line per
generation (or per RL-only evaluation), and the logbook files rewritten as the run goes, so
``reproduce --status`` can tell how far a running run has come.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

from evorl_deap.experiments import folder as fs

__all__ = ["Progress"]


class Progress:
    """A tqdm bar over training episodes and one printed line per generation.

    :param total: the run's budget in training episodes.
    :param label: the bar's title (the run's name).
    :param enabled: ``False`` prints and draws nothing (grid workers, tests).
    :param folder: the run folder, whose logbook files are rewritten after every generation.
    :param every: RL-only: training episodes between printed lines and logbook writes (its
        evaluations come every 10 episodes; the logbook is rewritten at this coarser pace).
    :param report: called with the training episodes reached, each time the run reaches a
        generation or an evaluation point (a grid's bar sums them; see
        :func:`~evorl_deap.experiments.run_grid`).
    """

    def __init__(self, total: int, label: str, enabled: bool = True, folder: Path | None = None,
                 every: int = 1, report: Callable[[int], None] | None = None):
        self.enabled = enabled
        self.report = report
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
        if self.report is not None:
            self.report(episodes)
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
        best = logbook.chapters["fitness"][-1]["max"]
        if row["episodes"] % self.every and row["episodes"] < self.total:
            return
        if self.folder is not None:
            fs.write_logbook(self.folder, logbook)
        self.line(
            f"eval {point:>4d}  episodes {row['episodes']:>8,d}  steps {row['steps']:>10,d}  "
            f"greedy return {best:>9.2f}"
        )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
