"""The batched face of a compiled tree: condition bits and a decision table.

Every distinct condition of a tree becomes one strict comparison ``sign * x[feature] <
bound`` (``x <= t`` is ``x < nextafter(t, inf)``, ``x > t`` is ``-x < -t``; exact in float64,
and in float32 with float32 bounds from :func:`f32_bounds`, and False for NaN as in the
scalar face). A row's outcome bits, packed into an integer, index a table of decisions that
:class:`MaskRun` computes once from the tree by the node table's rules over all bit
patterns; trees with too many distinct conditions for a table run :class:`MaskRun` on the
batch's own bits instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evorl_deap.bt.codegen import ParsedNode
from evorl_deap.bt.nodes import NODES

__all__ = ["DecisionTable", "MaskRun", "comparisons", "conditions_of", "f32_bounds"]


def conditions_of(root: ParsedNode) -> list[tuple[str, int, float]]:
    """The distinct conditions ``(name, feature, threshold)`` of a tree, in tick order."""
    found: dict[tuple[str, int, float], None] = {}
    stack = [root]
    while stack:
        node = stack.pop()
        if node.type.kind == "condition":
            found.setdefault((node.type.name, node.feature, node.threshold), None)
        stack.extend(reversed(node.kids))
    return list(found)


def comparisons(conds: list[tuple[str, int, float]],
                width: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(features, signs, bounds)`` of the conditions as float64 strict comparisons,
    padded to ``width`` columns with ones that are always False (``0 < -inf``)."""
    feat = np.zeros(width, dtype=np.intp)
    sign = np.ones(width, dtype=np.float64)
    bound = np.full(width, -np.inf, dtype=np.float64)
    for j, (name, f, t) in enumerate(conds):
        row = NODES[name]
        feat[j] = f
        sign[j] = row.sign
        s = row.sign * t
        bound[j] = s if row.strict else np.nextafter(s, np.inf)
    return feat, sign, bound


def f32_bounds(conds: list[tuple[str, int, float]], width: int) -> np.ndarray:
    """Bounds ``b`` with ``sign * x < b`` exactly equal to each condition for float32 ``x``.

    For float32 ``y`` and real ``s``: ``y < s`` iff ``y < c``, ``c`` the least float32 >= s;
    and ``y <= s`` iff ``y < c``, ``c`` the least float32 > s.
    """
    out = np.full(width, -np.inf, dtype=np.float32)
    inf32 = np.float32(np.inf)
    with np.errstate(over="ignore"):
        for j, (name, _, t) in enumerate(conds):
            row = NODES[name]
            s = row.sign * t
            c = np.float32(s)
            if float(c) < s or (not row.strict and float(c) == s):
                c = np.nextafter(c, inf32)
            out[j] = c
    return out


class MaskRun:
    """Batched reference tick over a boolean matrix of condition outcomes.

    :param bits: ``(rows, m)`` outcomes, column ``index[condition]`` per condition.
    :param index: column of each ``(name, feature, threshold)``.
    :ivar out: the decision per row after :meth:`run`: an action, or ``-1``.
    """

    def __init__(self, bits: np.ndarray, index: dict) -> None:
        self.bits = bits
        self.index = index
        self.free = np.ones(bits.shape[0], dtype=bool)
        self.out = np.full(bits.shape[0], -1, dtype=np.int64)

    def run(self, node: ParsedNode, act: np.ndarray) -> np.ndarray:
        """Tick ``node`` on rows ``act`` (all unclaimed); returns rows that ended SUCCESS."""
        t = node.type
        if t.kind == "condition":
            return act & self.bits[:, self.index[(t.name, node.feature, node.threshold)]]
        if node.claims:
            if t.kind == "action":
                self.out[act] = node.action
            self.free &= ~act
            return np.zeros_like(act)
        if t.arity == 1:
            succ = self.run(node.kids[0], act)
        elif t.ticks_all:
            succ = self._parallel(node, act)
        elif t.join == "all":
            succ = act
            for kid in node.kids:
                succ = self.run(kid, succ)
        else:
            succ = np.zeros_like(act)
            live = act
            for kid in node.kids:
                s = self.run(kid, live)
                succ |= s
                live = live & self.free & ~s
        return act & self.free & ~succ if t.negate else succ

    def _parallel(self, node: ParsedNode, act: np.ndarray) -> np.ndarray:
        hits = np.zeros_like(act)  # rows where some child settled the status
        is_all = node.type.join == "all"
        for kid in node.kids:
            live = act & self.free
            s = self.run(kid, live)
            hits |= (live & self.free & ~s) if is_all else s
        return act & self.free & (~hits if is_all else hits)


@dataclass(frozen=True, eq=False)
class DecisionTable:
    """An instinct's batched face as data, for code that ticks many instincts at once.

    For an observation ``x`` (a flat row of ``n_features`` values of dtype ``t``), bit ``j``
    is ``signs[t][j] * x[features[j]] < bounds[t][j]`` (each condition as one strict
    comparison, exact in both float32 and float64), and the decision is
    ``table[sum(bit_j << j)]``: an action, or ``-1`` where the learner decides.
    """

    #: Feature index of each condition, shape ``(m,)``.
    features: np.ndarray
    #: ``{np.float32: (m,), np.float64: (m,)}`` signs (``+1`` for ``le``, ``-1`` for ``gt``).
    signs: dict
    #: ``{np.float32: (m,), np.float64: (m,)}`` strict upper bounds of the signed values.
    bounds: dict
    #: Decision per bit pattern, shape ``(2**m,)``, int64.
    table: np.ndarray

    @property
    def n_conditions(self) -> int:
        return len(self.features)

    @property
    def claims_everything(self) -> bool:
        """True if every bit pattern gives an action: the learner is never asked."""
        return bool((self.table >= 0).all())

    @property
    def claims_nothing(self) -> bool:
        """True if no bit pattern gives an action: the learner decides every step."""
        return bool((self.table < 0).all())
