"""Reference semantics of every node, table-driven (tests evorl_deap/bt/nodes.py)."""

from __future__ import annotations

import pytest
from deap import gp

from evorl_deap.bt import LEARN, Status, tick
from evorl_deap.bt.nodes import (
    Action,
    Gt,
    Invert,
    Le,
    Learn,
    ParallelAll,
    ParallelOne,
    Repeat,
    Selector2,
    Selector3,
    Sequence2,
    Sequence3,
    UntilFail,
)

S, F, R = Status.SUCCESS, Status.FAILURE, Status.RUNNING


class Fixed:
    """A test leaf returning a fixed status (and claiming ``claim`` when running)."""

    name = "fixed"

    def __init__(self, status, claim=None):
        self.status, self.claim, self.ticks = status, claim, 0

    def tick(self, obs, ctx):
        self.ticks += 1
        ctx.trace.append(f"fixed{self.claim}")
        if self.status is R:
            ctx.claim(self.claim if self.claim is not None else LEARN)
        return self.status


@pytest.mark.parametrize(
    ("node", "obs", "expected"),
    [
        (Le(0, 0.5), [0.4], S), (Le(0, 0.5), [0.5], S), (Le(0, 0.5), [0.6], F),
        (Gt(0, 0.5), [0.6], S), (Gt(0, 0.5), [0.5], F), (Gt(0, 0.5), [0.4], F),
        (Le(1, -1.0), [9.0, -2.0], S), (Gt(1, -1.0), [9.0, -2.0], F),
        (Le(0, 0.0), [float("nan")], F), (Gt(0, 0.0), [float("nan")], F),
    ],
)
def test_conditions(node, obs, expected):
    status, decision, ctx = tick(node, obs)
    assert status is expected and decision is None and not ctx.claimed


def test_action_and_learn_claim_and_run():
    status, decision, ctx = tick(Action(1), [0.0])
    assert (status, decision, ctx.claimed) == (R, 1, True)
    status, decision, ctx = tick(Learn(), [0.0])
    assert (status, decision, ctx.claimed, ctx.decision) == (R, None, True, LEARN)


# (composite class, child statuses, expected status, number of children ticked)
COMPOSITE_TABLE = [
    (Sequence2, (S, S), S, 2), (Sequence2, (S, F), F, 2), (Sequence2, (F, S), F, 1),
    (Sequence2, (R, S), R, 1), (Sequence2, (S, R), R, 2),
    (Sequence3, (S, S, S), S, 3), (Sequence3, (S, F, S), F, 2), (Sequence3, (S, S, R), R, 3),
    (Selector2, (F, F), F, 2), (Selector2, (F, S), S, 2), (Selector2, (S, F), S, 1),
    (Selector2, (R, F), R, 1), (Selector2, (F, R), R, 2),
    (Selector3, (F, F, F), F, 3), (Selector3, (F, S, F), S, 2), (Selector3, (F, F, R), R, 3),
    (ParallelAll, (S, S), S, 2), (ParallelAll, (S, F), F, 2), (ParallelAll, (F, R), F, 2),
    (ParallelAll, (R, S), R, 2), (ParallelAll, (R, R), R, 2),
    (ParallelOne, (F, F), F, 2), (ParallelOne, (F, S), S, 2), (ParallelOne, (R, S), S, 2),
    (ParallelOne, (R, F), R, 2), (ParallelOne, (F, R), R, 2),
    (Invert, (S,), F, 1), (Invert, (F,), S, 1), (Invert, (R,), R, 1),
]


@pytest.mark.parametrize(("cls", "child_statuses", "expected", "n_ticked"), COMPOSITE_TABLE)
def test_composites(cls, child_statuses, expected, n_ticked):
    kids = [Fixed(st, claim=k) for k, st in enumerate(child_statuses)]
    status, _, _ = tick(cls(*kids), [0.0])
    assert status is expected
    assert [k.ticks for k in kids] == [1] * n_ticked + [0] * (len(kids) - n_ticked)


@pytest.mark.parametrize(
    ("cls", "child", "limit", "expected", "ticks"),
    [
        (Repeat, S, 3, S, 3), (Repeat, F, 3, F, 1), (Repeat, R, 3, R, 1), (Repeat, S, 1, S, 1),
        (UntilFail, F, 3, S, 1), (UntilFail, R, 3, R, 1), (UntilFail, S, 3, F, 3),
        (UntilFail, S, 5, F, 5),
    ],
)
def test_bounded_loops(cls, child, limit, expected, ticks):
    kid = Fixed(child)
    status, _, _ = tick(cls(kid, limit=limit), [0.0])
    assert status is expected and kid.ticks == ticks


def test_first_claim_wins_across_nested_composites():
    # parallel ticks both subtrees: a2 is ticked after a1 claimed, and changes nothing
    root = ParallelAll(Selector2(Le(0, 0.0), Action(1)), Sequence2(Gt(0, 0.0), Action(2)))
    status, decision, ctx = tick(root, [0.5])
    assert decision == 1 and status is R
    assert ctx.trace == ["parallel_all", "selector", "le", "a1", "sequence", "gt", "a2"]
    # learn claims first: the later action is silent
    root = ParallelOne(Invert(Learn()), Action(0))
    status, decision, ctx = tick(root, [0.5])
    assert decision is None and ctx.decision is LEARN and ctx.trace[-1] == "a0"
    # a selector whose first branch fails reaches the action in its second branch
    root = Selector2(Sequence2(Le(0, 0.0), Action(0)), Sequence2(Gt(0, 0.2), Action(1)))
    assert tick(root, [-1.0])[1] == 0
    assert tick(root, [0.5])[1] == 1
    assert tick(root, [0.1])[1] is None


def test_pset_objects_build_reference_trees(full_pset):
    tree = gp.PrimitiveTree.from_string("selector(sequence(gt(x0, 0.0), a1), a2)", full_pset)
    root = gp.compile(tree, full_pset)
    assert tick(root, [0.5, 0, 0])[1] == 1 and tick(root, [-0.5, 0, 0])[1] == 2


def test_bad_arity_and_limit():
    with pytest.raises(ValueError, match="children"):
        Sequence2(Action(0))
    with pytest.raises(ValueError, match="limit"):
        Repeat(Action(0), limit=0)
