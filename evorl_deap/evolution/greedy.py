"""The mature learners' greedy actions where the instinct is silent: ``greedy(members, obs)``.

Maturity asks one of these for the actions of the rows its instinct leaves to the learner,
row ``r`` acted by member ``members[r]``: frozen Q-tables (:class:`TableGreedy`), stacked
networks (:class:`StackedGreedy`) or, for EA-only, a default action (:class:`DefaultAction`).
"""

from __future__ import annotations

import numpy as np

from evorl_deap.learners import StackedQ

__all__ = ["DefaultAction", "StackedGreedy", "TableGreedy"]


class TableGreedy:
    """Greedy actions of frozen Q-tables: one argmax per cell, computed once (``members``:
    of those tables only, each then called by its position there; ``None``: all)."""

    def __init__(self, stacked: StackedQ, members: np.ndarray | None = None) -> None:
        self.index = stacked.binning.index_batch
        self.best = (stacked.q if members is None else stacked.q[members]).argmax(axis=2)

    def __call__(self, members: np.ndarray, obs: np.ndarray) -> np.ndarray:
        return self.best[members, self.index(obs)]


class StackedGreedy:
    """Greedy actions of stacked networks."""

    def __init__(self, stacked) -> None:
        self.stacked = stacked

    def __call__(self, members: np.ndarray, obs: np.ndarray) -> np.ndarray:
        return self.stacked.act(members, obs, explore=False)


class DefaultAction:
    """EA-only: silent ticks take the default action."""

    def __init__(self, action: int) -> None:
        self.action = int(action)

    def __call__(self, members: np.ndarray, obs: np.ndarray) -> np.ndarray:
        return np.full(members.size, self.action, dtype=np.int64)
