"""Behaviour-tree statuses and the reference semantics of every node type.

This module is the executable form of DESIGN.md's status table, written for clarity rather
than speed: :func:`tick` walks a tree of node objects exactly as the table says, including
status propagation after a claim. :mod:`evorl_deap.bt.compile` produces the fast scalar and
batched forms and is tested against this reference.

The one idea a reader needs: a tick is stateless, and its **decision** is the first claim in
tick order (an action ``a<k>`` or ``learn``); later claims in the same tick change nothing.
Before the first claim every status is SUCCESS or FAILURE, since only actions and ``learn``
return RUNNING.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence

__all__ = [
    "Status",
    "LEARN",
    "BTNode",
    "Condition",
    "Le",
    "Gt",
    "Action",
    "Learn",
    "Sequence2",
    "Selector2",
    "Sequence3",
    "Selector3",
    "ParallelAll",
    "ParallelOne",
    "Invert",
    "Repeat",
    "UntilFail",
    "TickContext",
    "tick",
    "NODE_CLASSES",
    "COMPOSITES",
    "DECORATORS",
    "CONDITIONS",
]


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
    """Base of all nodes: ``tick(obs, ctx) -> Status``."""

    __slots__ = ()
    name = "node"

    def tick(self, obs: Sequence[float], ctx: TickContext) -> Status:
        raise NotImplementedError


class Condition(BTNode):
    """Compares feature ``feature`` (an index) against threshold ``threshold``."""

    __slots__ = ("feature", "threshold")

    def __init__(self, feature: int, threshold: float) -> None:
        self.feature = int(feature)
        self.threshold = float(threshold)

    def test(self, value: float) -> bool:
        raise NotImplementedError

    def tick(self, obs: Sequence[float], ctx: TickContext) -> Status:
        ctx.trace.append(self.name)
        return Status.SUCCESS if self.test(obs[self.feature]) else Status.FAILURE


class Le(Condition):
    """``le(feature, t)``: SUCCESS if ``obs[feature] <= t``, else FAILURE; never RUNNING."""

    __slots__ = ()
    name = "le"

    def test(self, value: float) -> bool:
        return value <= self.threshold


class Gt(Condition):
    """``gt(feature, t)``: SUCCESS if ``obs[feature] > t``, else FAILURE; never RUNNING."""

    __slots__ = ()
    name = "gt"

    def test(self, value: float) -> bool:
        return value > self.threshold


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


class _Composite(BTNode):
    __slots__ = ("children",)
    arity = 2

    def __init__(self, *children: BTNode) -> None:
        if len(children) != self.arity:
            raise ValueError(
                f"{self.name} takes {self.arity} children; got {len(children)}"
            )
        self.children = tuple(children)


class Sequence2(_Composite):
    """``sequence``: ticks children left to right; returns the first status that is not
    SUCCESS; SUCCESS if all succeed."""

    __slots__ = ()
    name = "sequence"

    def tick(self, obs: Sequence[float], ctx: TickContext) -> Status:
        ctx.trace.append(self.name)
        for child in self.children:
            status = child.tick(obs, ctx)
            if status is not Status.SUCCESS:
                return status
        return Status.SUCCESS


class Sequence3(Sequence2):
    """``sequence3``: :class:`Sequence2` with three children."""

    __slots__ = ()
    name = "sequence3"
    arity = 3


class Selector2(_Composite):
    """``selector`` (fallback): ticks children left to right; returns the first status that
    is not FAILURE; FAILURE if all fail."""

    __slots__ = ()
    name = "selector"

    def tick(self, obs: Sequence[float], ctx: TickContext) -> Status:
        ctx.trace.append(self.name)
        for child in self.children:
            status = child.tick(obs, ctx)
            if status is not Status.FAILURE:
                return status
        return Status.FAILURE


class Selector3(Selector2):
    """``selector3``: :class:`Selector2` with three children."""

    __slots__ = ()
    name = "selector3"
    arity = 3


class ParallelAll(_Composite):
    """``parallel_all`` (parallel-sequence): ticks every child; FAILURE if any failed, else
    RUNNING if any is running, else SUCCESS."""

    __slots__ = ()
    name = "parallel_all"

    def tick(self, obs: Sequence[float], ctx: TickContext) -> Status:
        ctx.trace.append(self.name)
        statuses = [child.tick(obs, ctx) for child in self.children]
        if Status.FAILURE in statuses:
            return Status.FAILURE
        if Status.RUNNING in statuses:
            return Status.RUNNING
        return Status.SUCCESS


class ParallelOne(_Composite):
    """``parallel_one`` (parallel-selector): ticks every child; SUCCESS if any succeeded,
    else RUNNING if any is running, else FAILURE."""

    __slots__ = ()
    name = "parallel_one"

    def tick(self, obs: Sequence[float], ctx: TickContext) -> Status:
        ctx.trace.append(self.name)
        statuses = [child.tick(obs, ctx) for child in self.children]
        if Status.SUCCESS in statuses:
            return Status.SUCCESS
        if Status.RUNNING in statuses:
            return Status.RUNNING
        return Status.FAILURE


class Invert(_Composite):
    """``invert``: swaps SUCCESS and FAILURE; RUNNING passes through."""

    __slots__ = ()
    name = "invert"
    arity = 1

    def tick(self, obs: Sequence[float], ctx: TickContext) -> Status:
        ctx.trace.append(self.name)
        status = self.children[0].tick(obs, ctx)
        if status is Status.SUCCESS:
            return Status.FAILURE
        if status is Status.FAILURE:
            return Status.SUCCESS
        return status


class _Loop(_Composite):
    __slots__ = ("limit",)
    arity = 1

    def __init__(self, child: BTNode, limit: int = 3) -> None:
        super().__init__(child)
        if int(limit) != limit or limit < 1:
            raise ValueError(f"limit must be an integer >= 1; got {limit!r}")
        self.limit = int(limit)


class Repeat(_Loop):
    """``repeat``: the paper's Repeater, bounded: ticks its child up to ``limit`` times,
    returning at once a status that is not SUCCESS; SUCCESS after ``limit`` successes."""

    __slots__ = ()
    name = "repeat"

    def tick(self, obs: Sequence[float], ctx: TickContext) -> Status:
        ctx.trace.append(self.name)
        for _ in range(self.limit):
            status = self.children[0].tick(obs, ctx)
            if status is not Status.SUCCESS:
                return status
        return Status.SUCCESS


class UntilFail(_Loop):
    """``until_fail``: the paper's Repeat-Until-Fail, bounded: ticks its child until it
    returns FAILURE (then SUCCESS), returns RUNNING at once if the child runs, and FAILURE if
    the child succeeded ``limit`` times in a row (the bound cut the loop off)."""

    __slots__ = ()
    name = "until_fail"

    def tick(self, obs: Sequence[float], ctx: TickContext) -> Status:
        ctx.trace.append(self.name)
        for _ in range(self.limit):
            status = self.children[0].tick(obs, ctx)
            if status is Status.FAILURE:
                return Status.SUCCESS
            if status is Status.RUNNING:
                return status
        return Status.FAILURE


#: Composite and decorator classes by their node name (the name in ``str(tree)``).
NODE_CLASSES: dict[str, type[BTNode]] = {
    cls.name: cls
    for cls in (
        Sequence2, Selector2, Sequence3, Selector3, ParallelAll, ParallelOne,
        Invert, Repeat, UntilFail, Le, Gt,
    )
}
COMPOSITES = ("sequence", "selector", "sequence3", "selector3", "parallel_all", "parallel_one")
DECORATORS = ("invert", "repeat", "until_fail")
CONDITIONS = ("le", "gt")


def tick(root: BTNode, obs: Sequence[float]) -> tuple[Status, int | None, TickContext]:
    """Tick ``root`` once on ``obs`` by the reference semantics.

    :param root: a tree of node objects.
    :param obs: one observation, indexable by feature.
    :returns: ``(status of the root, decision, context)``: the decision is the claimed
        action, or ``None`` if ``learn`` claimed the tick or nothing did (silent); the
        context tells those two apart (``ctx.claimed``) and holds the tick trace.
    """
    ctx = TickContext()
    status = root.tick(obs, ctx)
    decision = ctx.decision if isinstance(ctx.decision, int) else None
    return status, decision, ctx
