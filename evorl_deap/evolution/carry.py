"""Bringing an evaluation's learned state back from another process, or saying it is lost.

``evaluate`` sets ``individual.learned`` and ``individual.stats``; in a worker process that
individual is a copy, and a plain ``pool.map(toolbox.evaluate, population)`` (what DEAP's
stock algorithms call) returns only the fitness. Two things follow:

* our maps (:class:`~evorl_deap.evolution.parallel.ProcessMap`, ``RayMap``) run every call
  through :func:`carry_call`, which returns the item's ``learned`` and ``stats`` with the
  result, and :func:`write_back` sets them on the caller's own objects;
* a fitness that ``evaluate`` returns is a :class:`FitnessValues` tuple. When one is
  unpickled in another process than the one that computed it, no carrier handled it, so the
  state is lost: that process gets a plain tuple and one :class:`LearnedStateLost` warning
  (Python's default filter shows it once per session) naming the fix.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from typing import Any

__all__ = ["Carried", "FitnessValues", "LearnedStateLost", "carry_call", "write_back"]

LOST_MESSAGE = (
    "toolbox.evaluate ran in another process through a map that does not bring the learned "
    "state back (e.g. a multiprocessing Pool's map as toolbox.map): the individuals keep no "
    "learned state and no statistics, so there is no Lamarckian inheritance. Use the map of "
    "make_toolbox(..., workers=N) (or evorl_deap.evolution.parallel.ProcessMap) as "
    "toolbox.map, or run evorl_deap.ea_evorl / evorl_deap.algorithms, which carry it back "
    "from any map."
)


class LearnedStateLost(RuntimeWarning):
    """An evaluation's learned state stayed in the worker process that computed it."""


def _arrived(values: tuple, pid: int) -> tuple:
    if pid != os.getpid():
        warnings.warn(LOST_MESSAGE, LearnedStateLost, stacklevel=2)
        return tuple(values)
    return FitnessValues(values)


class FitnessValues(tuple):
    """A fitness tuple that knows the process it was computed in (see the module docstring).

    Everywhere else it is a plain tuple: DEAP assigns it to ``ind.fitness.values`` as is.
    """

    __slots__ = ()

    def __new__(cls, values):
        return super().__new__(cls, values)

    def __reduce__(self):
        return _arrived, (tuple(self), os.getpid())


@dataclass(frozen=True)
class Carried:
    """A map call's result with the item's learned state and statistics, if it has them."""

    value: Any
    has_state: bool
    learned: Any = None
    stats: Any = None


def carry_call(fn, item) -> Carried:
    """``fn(item)``, with what ``fn`` left in ``item.learned`` and ``item.stats``."""
    value = fn(item)
    if isinstance(value, FitnessValues):
        value = tuple(value)
    if not hasattr(item, "learned"):
        return Carried(value, False)
    return Carried(value, True, getattr(item, "learned", None), getattr(item, "stats", None))


def write_back(items, carried) -> list:
    """Set each carried state on its own item (the caller's object) and return the values."""
    out = []
    for item, c in zip(items, carried):
        if c.has_state:
            item.learned = c.learned
            item.stats = c.stats
        out.append(c.value)
    return out
