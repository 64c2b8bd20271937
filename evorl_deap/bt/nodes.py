"""The node table: every behaviour-tree node type, and the reference semantics of a tick.

:data:`NODE_TYPES` has one :class:`NodeType` per node type: its name, its children, its
status rule in words and as data, its render label and whether it is on by default. The pset
(:mod:`~evorl_deap.bt.pset`), the generator (:mod:`~evorl_deap.bt.generate`), both compiled
faces (:mod:`~evorl_deap.bt.compile`), variation and rendering read only this table, so a new
node type whose status rule is a combination the table already describes (an ordered or
parallel ``all`` / ``any`` over its children, optionally negated, or a comparison) is one
entry here.

The one idea a reader needs: a tick is stateless, and its **decision** is the first claim in
tick order (an action ``a<k>`` or ``learn``); later claims in the same tick change nothing.
Before the first claim every status is SUCCESS or FAILURE, since only actions and ``learn``
return RUNNING. So a composite's effect on the decision is fixed by three facts: which
boolean it computes over its children (``join``, ``negate``) and whether it ticks every child
(``ticks_all``) or stops at the first child that settles its status. Ticking a child again
within one tick repeats its status and claims nothing new, which is why the paper's
Repeater and Repeat-Until-Fail need no bound here: ``repeat`` acts as its child, and
``until_fail`` as ``invert``.

:func:`tick` walks a tree of reference nodes (:class:`Condition`, :class:`Action`,
:class:`Learn`, :class:`Composite`) with the full status rules, RUNNING included, written for
clarity rather than speed; the compiled faces are tested against it.
"""

from __future__ import annotations

import enum
import operator
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

__all__ = [
    "ACTION",
    "Action",
    "BTNode",
    "Behaviour",
    "COMPOSITES",
    "CONDITIONS",
    "Composite",
    "Condition",
    "DECORATORS",
    "Feature",
    "KINDS",
    "LEARN",
    "Learn",
    "NODES",
    "NODE_TYPES",
    "NodeType",
    "PARALLELS",
    "Status",
    "TickContext",
    "tick",
]


class Behaviour:
    """DEAP type tag of every behaviour-tree node (what a node returns when ticked)."""


class Feature:
    """DEAP type tag of an observation feature terminal (``x0``, ``x1``, ...)."""


class Status(enum.IntEnum):
    """The three statuses a node returns when ticked."""

    SUCCESS = 1
    FAILURE = 2
    RUNNING = 3


class _LearnMarker:
    """The decision made by ``learn``: the step belongs to the learner."""

    __slots__ = ()

    def __repr__(self) -> str:
        return "LEARN"

    def __reduce__(self) -> str:
        return "LEARN"


#: Sentinel recorded by :class:`TickContext` when ``learn`` claims a tick.
LEARN = _LearnMarker()

#: Node kinds: how a node type takes part in a tree (and in generation's slot roles).
KINDS = ("condition", "action", "learn", "composite", "decorator")
_COMPARE = {"<=": operator.le, "<": operator.lt, ">": operator.gt, ">=": operator.ge}
_JOINS = ("all", "any")


@dataclass(frozen=True)
class NodeType:
    """One row of the node table.

    :param name: the name in ``str(tree)`` and in ``make_pset(nodes=...)`` (``a<k>`` stands
        for the action terminals ``a0``, ``a1``, ...).
    :param kind: one of :data:`KINDS`.
    :param arity: number of ``Behaviour`` children (0 for conditions, which take a
        ``Feature`` terminal and a ``float`` threshold instead).
    :param semantics: the status rule in words (the docs' node table).
    :param default: whether :data:`~evorl_deap.bt.pset.DEFAULT_NODES` holds it.
    :param join: composites and decorators: ``"all"`` if the node's pre-claim status is
        SUCCESS iff every child succeeds, ``"any"`` if iff some child succeeds (one child:
        either).
    :param negate: swap SUCCESS and FAILURE of the joined status.
    :param ticks_all: tick every child (a parallel), rather than children in order until
        one settles the status (SUCCESS ends ``any``, FAILURE ends ``all``, RUNNING both).
    :param op: conditions: the comparison ``feature op threshold`` (``"<="``, ``"<"``,
        ``">"`` or ``">="``).
    :param label: the render label, a format string over ``name``, ``feature``,
        ``threshold`` (its ``repr``) and ``action``.
    """

    name: str
    kind: str
    arity: int
    semantics: str
    default: bool = False
    join: str = "all"
    negate: bool = False
    ticks_all: bool = False
    op: str = ""
    label: str = "{name}"

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {list(KINDS)}; got {self.kind!r}")
        if self.join not in _JOINS:
            raise ValueError(f"join must be one of {list(_JOINS)}; got {self.join!r}")
        if (self.kind == "condition") != (self.op in _COMPARE):
            raise ValueError(f"op must be one of {list(_COMPARE)} exactly for conditions; "
                             f"got kind={self.kind!r}, op={self.op!r}")
        branches = {"composite": self.arity >= 2, "decorator": self.arity == 1}
        if not branches.get(self.kind, self.arity == 0):
            raise ValueError(f"arity {self.arity} does not fit kind {self.kind!r}")

    @property
    def args(self) -> tuple[type, ...]:
        """The DEAP argument types of the primitive (``()`` for a terminal)."""
        return (Feature, float) if self.kind == "condition" else (Behaviour,) * self.arity

    @property
    def sign(self) -> float:
        """Conditions: ``+1`` if the test is an upper bound on the feature, ``-1`` if lower."""
        return 1.0 if self.op in ("<=", "<") else -1.0

    @property
    def strict(self) -> bool:
        """Conditions: whether the comparison excludes equality."""
        return self.op in ("<", ">")

    def test(self, value: float, threshold: float) -> bool:
        """Conditions: whether ``value`` passes (always False for NaN)."""
        return _COMPARE[self.op](value, threshold)

    def __call__(self, *args: Any) -> BTNode:
        """A reference node of this type (what ``gp.compile`` builds from the pset)."""
        if self.kind == "condition":
            return Condition(self, *args)
        if self.kind == "action":
            return Action(*args)
        if self.kind == "learn":
            return Learn(*args)
        return Composite(self, *args)


#: The node table, in the order nodes are registered in a pset (which fixes generation).
NODE_TYPES: tuple[NodeType, ...] = (
    NodeType("sequence", "composite", 2, default=True, join="all",
             semantics="ticks children in order; the first status that is not SUCCESS, "
                       "else SUCCESS"),
    NodeType("selector", "composite", 2, default=True, join="any",
             semantics="ticks children in order; the first status that is not FAILURE, "
                       "else FAILURE"),
    NodeType("sequence3", "composite", 3, join="all",
             semantics="``sequence`` with three children"),
    NodeType("selector3", "composite", 3, join="any",
             semantics="``selector`` with three children"),
    NodeType("parallel_all", "composite", 2, join="all", ticks_all=True,
             semantics="ticks every child; FAILURE if any failed, else RUNNING if any "
                       "runs, else SUCCESS"),
    NodeType("parallel_one", "composite", 2, join="any", ticks_all=True,
             semantics="ticks every child; SUCCESS if any succeeded, else RUNNING if any "
                       "runs, else FAILURE"),
    NodeType("invert", "decorator", 1, default=True, negate=True,
             semantics="swaps SUCCESS and FAILURE; RUNNING passes through"),
    NodeType("repeat", "decorator", 1,
             semantics="the paper's Repeater: ticks its child again after each SUCCESS; a "
                       "stateless child repeats its status, so it returns its child's status"),
    NodeType("until_fail", "decorator", 1, negate=True,
             semantics="the paper's Repeat-Until-Fail: SUCCESS once its child fails, RUNNING "
                       "if it runs; a stateless child that succeeds would succeed forever, so "
                       "then FAILURE (it acts as ``invert``)"),
    NodeType("le", "condition", 0, default=True, op="<=", label="{feature} <= {threshold}",
             semantics="``le(x, t)``: SUCCESS if feature ``x`` is ``<= t``, else FAILURE"),
    NodeType("gt", "condition", 0, default=True, op=">", label="{feature} > {threshold}",
             semantics="``gt(x, t)``: SUCCESS if feature ``x`` is ``> t``, else FAILURE"),
    NodeType("learn", "learn", 0, default=True,
             semantics="claims the step for the learner and returns RUNNING"),
)

#: The action terminals ``a0``, ``a1``, ...: always registered, so not in :data:`NODE_TYPES`.
ACTION = NodeType("a<k>", "action", 0, default=True, label="a{action}",
                  semantics="claims environment action *k* and returns RUNNING")

#: Node types by name (read-only).
NODES: Mapping[str, NodeType] = MappingProxyType({t.name: t for t in NODE_TYPES})
#: Names by kind, and of the nodes that tick every child: views of the table for hot loops.
COMPOSITES = tuple(t.name for t in NODE_TYPES if t.kind == "composite")
DECORATORS = tuple(t.name for t in NODE_TYPES if t.kind == "decorator")
CONDITIONS = tuple(t.name for t in NODE_TYPES if t.kind == "condition")
PARALLELS = tuple(t.name for t in NODE_TYPES if t.ticks_all)


class TickContext:
    """Claim bookkeeping for one tick: the first claim wins.

    :ivar claimed: whether anything claimed the tick yet.
    :ivar decision: the claimed action (``int``), :data:`LEARN`, or ``None`` while unclaimed.
    :ivar trace: names of the nodes ticked, in tick order (for tests and debugging).
    """

    __slots__ = ("claimed", "decision", "trace")

    def __init__(self) -> None:
        self.claimed = False
        self.decision: int | _LearnMarker | None = None
        self.trace: list[str] = []

    def claim(self, decision: int | _LearnMarker) -> None:
        if not self.claimed:
            self.claimed = True
            self.decision = decision


class BTNode:
    """Base of the reference nodes: ``tick(obs, ctx) -> Status``."""

    __slots__ = ()
    name = "node"

    def tick(self, obs: Sequence[float], ctx: TickContext) -> Status:
        raise NotImplementedError


class Condition(BTNode):
    """A condition row of the table: compares feature ``feature`` (an index) against
    ``threshold``; SUCCESS or FAILURE, never RUNNING."""

    __slots__ = ("type", "feature", "threshold")

    def __init__(self, type_: NodeType, feature: int, threshold: float) -> None:
        self.type = type_
        self.feature = int(feature)
        self.threshold = float(threshold)

    @property
    def name(self) -> str:  # type: ignore[override]
        return self.type.name

    def tick(self, obs: Sequence[float], ctx: TickContext) -> Status:
        ctx.trace.append(self.name)
        passed = self.type.test(obs[self.feature], self.threshold)
        return Status.SUCCESS if passed else Status.FAILURE


class Action(BTNode):
    """``a<k>``: claims environment action ``k`` (if nothing claimed yet); returns RUNNING."""

    __slots__ = ("action",)

    def __init__(self, action: int) -> None:
        self.action = int(action)

    @property
    def name(self) -> str:  # type: ignore[override]
        return f"a{self.action}"

    def tick(self, obs: Sequence[float], ctx: TickContext) -> Status:
        ctx.trace.append(self.name)
        ctx.claim(self.action)
        return Status.RUNNING


class Learn(BTNode):
    """``learn``: claims the step for the learner (decision ``None``); returns RUNNING."""

    __slots__ = ()
    name = "learn"

    def tick(self, obs: Sequence[float], ctx: TickContext) -> Status:
        ctx.trace.append(self.name)
        ctx.claim(LEARN)
        return Status.RUNNING


_SWAP = {Status.SUCCESS: Status.FAILURE, Status.FAILURE: Status.SUCCESS,
         Status.RUNNING: Status.RUNNING}


class Composite(BTNode):
    """A composite or decorator row of the table over its children, ticked by the row's
    ``join``, ``ticks_all`` and ``negate``."""

    __slots__ = ("type", "children")

    def __init__(self, type_: NodeType, *children: BTNode) -> None:
        if len(children) != type_.arity:
            raise ValueError(
                f"{type_.name} takes {type_.arity} children; got {len(children)}"
            )
        self.type = type_
        self.children = tuple(children)

    @property
    def name(self) -> str:  # type: ignore[override]
        return self.type.name

    def tick(self, obs: Sequence[float], ctx: TickContext) -> Status:
        ctx.trace.append(self.name)
        # ``keep`` is the status that leaves the outcome open: SUCCESS for "all", FAILURE
        # for "any"; its opposite settles it.
        keep = Status.SUCCESS if self.type.join == "all" else Status.FAILURE
        if self.type.ticks_all:
            statuses = [child.tick(obs, ctx) for child in self.children]
            if _SWAP[keep] in statuses:
                status = _SWAP[keep]
            else:
                status = Status.RUNNING if Status.RUNNING in statuses else keep
        else:
            status = keep
            for child in self.children:
                status = child.tick(obs, ctx)
                if status is not keep:
                    break
        return _SWAP[status] if self.type.negate else status


def tick(root: BTNode, obs: Sequence[float]) -> tuple[Status, int | None, TickContext]:
    """Tick ``root`` once on ``obs`` by the reference semantics.

    :param root: a tree of reference nodes.
    :param obs: one observation, indexable by feature.
    :returns: ``(status of the root, decision, context)``: the decision is the claimed
        action, or ``None`` if ``learn`` claimed the tick or nothing did (silent); the
        context tells those two apart (``ctx.claimed``) and holds the tick trace.
    """
    ctx = TickContext()
    status = root.tick(obs, ctx)
    decision = ctx.decision if isinstance(ctx.decision, int) else None
    return status, decision, ctx
