"""TensorBoard event files of the per-generation statistics, beside the CSV and JSON lines.

One scalar per logbook column, at the generation as its step: the counters under
``progress/`` (``nevals``, ``episodes``, ``steps``, ``eval_steps``) and each chapter's
statistics under the chapter's name (``fitness/max``, ``instinct/avg``, ``size/avg``, ...),
so ``tensorboard --logdir DIR`` plots the run as it goes. Needs the ``tensorboard`` extra.
"""

from __future__ import annotations

import math
import numbers
import os

__all__ = ["TensorBoardLog", "logbook_scalars"]

_COUNTERS = ("nevals", "episodes", "steps", "eval_steps")


def logbook_scalars(logbook, index: int = -1) -> dict[str, float]:
    """``{tag: value}`` for one logbook row: the counters and every chapter's statistics.

    Non-numeric and non-finite entries are left out (TensorBoard cannot plot them).
    """
    row = logbook[index]
    out: dict[str, float] = {}
    for key in _COUNTERS:
        if isinstance(row.get(key), numbers.Real):
            out[f"progress/{key}"] = float(row[key])
    for name, chapter in logbook.chapters.items():
        for key, value in chapter[index].items():
            if key == "gen" or key in _COUNTERS or not isinstance(value, numbers.Real):
                continue
            if math.isfinite(float(value)):
                out[f"{name}/{key}"] = float(value)
    return out


class TensorBoardLog:
    """An ``on_generation`` hook that writes the newest logbook row as TensorBoard scalars.

    :param logdir: the folder of the event files (created if missing).
    :raises ImportError: naming the extra, if the ``tensorboard`` package is missing.
    """

    def __init__(self, logdir: str | os.PathLike):
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError as exc:
            raise ImportError(
                "TensorBoard logging needs the tensorboard package: "
                "pip install 'evorl-deap[tensorboard]'"
            ) from exc
        self.logdir = os.fspath(logdir)
        self._writer = SummaryWriter(log_dir=self.logdir)

    def __call__(self, gen: int, population, logbook) -> None:
        for tag, value in logbook_scalars(logbook).items():
            self._writer.add_scalar(tag, value, global_step=int(gen))
        self._writer.flush()

    def close(self) -> None:
        self._writer.close()

    def __getstate__(self):
        raise TypeError("a TensorBoardLog cannot be pickled; create one per process")
