"""Ticking many individuals' instincts at once, each on its own rows of one batch.

:class:`PopulationInstinct` holds the compiled instincts of a population (one pset) and
:meth:`PopulationInstinct.ticker` fixes which member ticks which row, so a loop that steps a
whole population's environments together pays a few numpy calls per step for all of them.
The one idea: every member's conditions are padded to one width and its decision table
appended to one long table, so a mixed batch is, per row, a few comparisons that make a code
and one lookup (a numba kernel: one call per step, whatever the number of rows); the results
equal each instinct's own ``batch`` row for row. It reads only the instincts'
public faces: :meth:`~evorl_deap.bt.compile.Instinct.decision_table` and, for a tree too
large to tabulate, :meth:`~evorl_deap.bt.compile.Instinct.batch`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

from evorl_deap.bt.compile import Instinct
from evorl_deap.kernels import interruptible

__all__ = ["PopulationInstinct", "Ticker"]


@interruptible
@njit(cache=True)
def _decide_kernel(obs, feat, sign, bound, offset, table):
    # Per row: bit j is (obs[feat[j]] * sign[j] < bound[j]) in the observation's dtype, the
    # bits (little-endian) index the member's slice of the concatenated decision table.
    rows, width = feat.shape
    actions = np.empty(rows, dtype=table.dtype)
    for r in range(rows):
        code = 0
        for j in range(width):
            if obs[r, feat[r, j]] * sign[r, j] < bound[r, j]:
                code |= 1 << j
        actions[r] = table[offset[r] + code]
    return actions


class PopulationInstinct:
    """The batched ticks of many instincts at once: row ``r`` is ticked by ``members[r]``.

    Each :class:`~evorl_deap.bt.compile.Instinct` turns a batch into condition bits (one
    strict comparison per distinct condition) and looks its decision up in a table; here the
    conditions of all members are padded to one width and the tables concatenated, so a
    mixed batch costs a few numpy calls instead of one call per member. Results equal
    ``instincts[m].batch(obs)`` row for row.

    :param instincts: compiled instincts of one pset.
    """

    def __init__(self, instincts: Sequence[Instinct]) -> None:
        self.instincts = list(instincts)
        n = len(self.instincts)
        decisions = [inst.decision_table() for inst in self.instincts]
        own = [i for i, d in enumerate(decisions) if d is not None]
        self.alone = np.ones(n, dtype=bool)
        self.alone[own] = False
        width = max([decisions[i].n_conditions for i in own], default=0)
        self.width = 8 if width <= 8 else 16
        self.feat = np.zeros((n, self.width), dtype=np.intp)
        self.sign = {t: np.ones((n, self.width), dtype=t) for t in (np.float32, np.float64)}
        self.bound = {t: np.full((n, self.width), -np.inf, dtype=t)
                      for t in (np.float32, np.float64)}
        self.offset = np.zeros(n, dtype=np.int64)
        #: Members whose tree claims every step (the learner is never asked).
        self.total = np.zeros(n, dtype=bool)
        #: Members whose tree claims no step (the learner decides everywhere, e.g. ``learn``).
        self.silent = np.zeros(n, dtype=bool)
        tables = []
        start = 0
        for i in own:
            # The compiled instinct's own conditions (bt.compile), so both faces share one
            # definition of each comparison.
            d = decisions[i]
            m = d.n_conditions
            self.feat[i, :m] = d.features
            for t in (np.float32, np.float64):
                self.sign[t][i, :m] = d.signs[t]
                self.bound[t][i, :m] = d.bounds[t]
            self.total[i] = d.claims_everything
            self.silent[i] = d.claims_nothing
            tables.append(d.table)
            self.offset[i] = start
            start += len(d.table)
        self.table = np.concatenate(tables) if tables else np.zeros(1, dtype=np.int64)

    def ticker(self, members: np.ndarray, n_features: int) -> Ticker:
        """A ticker for a fixed assignment of rows to members (cheap to tick every step)."""
        return Ticker(self, np.asarray(members, dtype=np.int64), n_features)

    def batch(self, obs: np.ndarray, members: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(actions, claimed)`` for ``obs`` of shape ``(n, n_features)``, row ``r`` ticked by
        instinct ``members[r]`` (``-1`` and ``False`` where the learner decides)."""
        arr = np.asarray(obs)
        if arr.ndim != 2:
            raise ValueError(f"obs must have shape (n, n_features); got {arr.shape}")
        actions = self.ticker(members, arr.shape[1]).decide(arr)
        return actions, actions >= 0


class Ticker:
    """:class:`PopulationInstinct` with each row's condition arrays gathered once.

    :ivar members: the member that ticks each row.
    :ivar silent: no member of the rows claims any state (every action is the learner's).
    """

    def __init__(self, pop: PopulationInstinct, members: np.ndarray, n_features: int) -> None:
        self.pop = pop
        self.members = members
        self.n_features = n_features
        self._feat = pop.feat[members]
        self._sign = {t: v[members] for t, v in pop.sign.items()}
        self._bound = {t: v[members] for t, v in pop.bound.items()}
        self._offset = pop.offset[members]
        self.silent = bool(pop.silent[members].all())
        alone = pop.alone[members]
        self._alone = [(int(m), np.flatnonzero(members == m))
                       for m in np.unique(members[alone]).tolist()]

    def select(self, keep: np.ndarray) -> Ticker:
        """The ticker of the rows where ``keep`` is True, in order."""
        return Ticker(self.pop, self.members[keep], self.n_features)

    def decide(self, obs: np.ndarray) -> np.ndarray:
        """Actions of every row (``-1``: the learner decides)."""
        if obs.dtype != np.float32 and obs.dtype != np.float64:
            obs = obs.astype(np.float64)
        dtype = obs.dtype.type
        if obs.ndim != 2 or obs.shape != (self.members.size, self.n_features):
            raise ValueError(f"obs must have shape ({self.members.size}, {self.n_features}); "
                             f"got {obs.shape}")
        actions = _decide_kernel(np.ascontiguousarray(obs), self._feat, self._sign[dtype],
                                 self._bound[dtype], self._offset, self.pop.table)
        for m, rows in self._alone:
            actions[rows] = self.pop.instincts[m].batch(obs[rows])[0]
        return actions
