"""The node table and the reference semantics of every node, table-driven
(tests evorl_deap/bt/nodes.py)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest
from deap import gp

from evorl_deap.bt import ALL_NODES, DEFAULT_NODES, LEARN, Status, tick
from evorl_deap.bt.nodes import ACTION, NODE_TYPES, NODES, Action, Learn, NodeType

S, F, R = Status.SUCCESS, Status.FAILURE, Status.RUNNING
CONCEPTS = Path(__file__).resolve().parents[2] / "docs" / "concepts.rst"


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
    ("name", "feature", "threshold", "obs", "expected"),
    [
        ("le", 0, 0.5, [0.4], S), ("le", 0, 0.5, [0.5], S), ("le", 0, 0.5, [0.6], F),
        ("gt", 0, 0.5, [0.6], S), ("gt", 0, 0.5, [0.5], F), ("gt", 0, 0.5, [0.4], F),
        ("le", 1, -1.0, [9.0, -2.0], S), ("gt", 1, -1.0, [9.0, -2.0], F),
        ("le", 0, 0.0, [float("nan")], F), ("gt", 0, 0.0, [float("nan")], F),
    ],
)
def test_conditions(name, feature, threshold, obs, expected):
    status, decision, ctx = tick(NODES[name](feature, threshold), obs)
    assert status is expected and decision is None and not ctx.claimed


def test_action_and_learn_claim_and_run():
    status, decision, ctx = tick(Action(1), [0.0])
    assert (status, decision, ctx.claimed) == (R, 1, True)
    status, decision, ctx = tick(Learn(), [0.0])
    assert (status, decision, ctx.claimed, ctx.decision) == (R, None, True, LEARN)
    assert ACTION(2).action == 2 and NODES["learn"]().name == "learn"


# (node name, child statuses, expected status, number of children ticked)
COMPOSITE_TABLE = [
    ("sequence", (S, S), S, 2), ("sequence", (S, F), F, 2), ("sequence", (F, S), F, 1),
    ("sequence", (R, S), R, 1), ("sequence", (S, R), R, 2),
    ("sequence3", (S, S, S), S, 3), ("sequence3", (S, F, S), F, 2),
    ("sequence3", (S, S, R), R, 3),
    ("selector", (F, F), F, 2), ("selector", (F, S), S, 2), ("selector", (S, F), S, 1),
    ("selector", (R, F), R, 1), ("selector", (F, R), R, 2),
    ("selector3", (F, F, F), F, 3), ("selector3", (F, S, F), S, 2),
    ("selector3", (F, F, R), R, 3),
    ("parallel_all", (S, S), S, 2), ("parallel_all", (S, F), F, 2),
    ("parallel_all", (F, R), F, 2), ("parallel_all", (R, S), R, 2),
    ("parallel_all", (R, R), R, 2),
    ("parallel_one", (F, F), F, 2), ("parallel_one", (F, S), S, 2),
    ("parallel_one", (R, S), S, 2), ("parallel_one", (R, F), R, 2),
    ("parallel_one", (F, R), R, 2),
    ("invert", (S,), F, 1), ("invert", (F,), S, 1), ("invert", (R,), R, 1),
    # A stateless child ticked again repeats its status: one tick settles the loop.
    ("repeat", (S,), S, 1), ("repeat", (F,), F, 1), ("repeat", (R,), R, 1),
    ("until_fail", (F,), S, 1), ("until_fail", (R,), R, 1), ("until_fail", (S,), F, 1),
]


@pytest.mark.parametrize(("name", "child_statuses", "expected", "n_ticked"), COMPOSITE_TABLE)
def test_composites(name, child_statuses, expected, n_ticked):
    kids = [Fixed(st, claim=k) for k, st in enumerate(child_statuses)]
    status, _, _ = tick(NODES[name](*kids), [0.0])
    assert status is expected
    assert [k.ticks for k in kids] == [1] * n_ticked + [0] * (len(kids) - n_ticked)


def test_every_branching_node_has_status_rows():
    covered = {row[0] for row in COMPOSITE_TABLE}
    for t in NODE_TYPES:
        if t.kind in ("composite", "decorator"):
            assert t.name in covered, f"{t.name} has no rows in COMPOSITE_TABLE"


def test_first_claim_wins_across_nested_composites():
    le, gt, seq, sel = NODES["le"], NODES["gt"], NODES["sequence"], NODES["selector"]
    # parallel ticks both subtrees: a2 is ticked after a1 claimed, and changes nothing
    root = NODES["parallel_all"](sel(le(0, 0.0), Action(1)), seq(gt(0, 0.0), Action(2)))
    status, decision, ctx = tick(root, [0.5])
    assert decision == 1 and status is R
    assert ctx.trace == ["parallel_all", "selector", "le", "a1", "sequence", "gt", "a2"]
    # learn claims first: the later action is silent
    root = NODES["parallel_one"](NODES["invert"](Learn()), Action(0))
    status, decision, ctx = tick(root, [0.5])
    assert decision is None and ctx.decision is LEARN and ctx.trace[-1] == "a0"
    # a selector whose first branch fails reaches the action in its second branch
    root = sel(seq(le(0, 0.0), Action(0)), seq(gt(0, 0.2), Action(1)))
    assert tick(root, [-1.0])[1] == 0
    assert tick(root, [0.5])[1] == 1
    assert tick(root, [0.1])[1] is None


def test_pset_objects_build_reference_trees(full_pset):
    tree = gp.PrimitiveTree.from_string("selector(sequence(gt(x0, 0.0), a1), a2)", full_pset)
    root = gp.compile(tree, full_pset)
    assert tick(root, [0.5, 0, 0])[1] == 1 and tick(root, [-0.5, 0, 0])[1] == 2


def test_bad_arity():
    with pytest.raises(ValueError, match="sequence takes 2 children; got 1"):
        NODES["sequence"](Action(0))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(kind="fork"), "kind must be one of"),
        (dict(join="xor"), "join must be one of"),
        (dict(op="<="), "op must be one of"),
        (dict(kind="condition"), "op must be one of"),
        (dict(arity=1), "arity 1 does not fit kind 'composite'"),
        (dict(kind="decorator"), "arity 2 does not fit kind 'decorator'"),
    ],
)
def test_bad_node_type(kwargs, match):
    args = dict(name="fork", kind="composite", arity=2, semantics="-") | kwargs
    with pytest.raises(ValueError, match=match):
        NodeType(**args)


def test_table_is_the_node_list():
    names = [t.name for t in NODE_TYPES]
    assert len(names) == len(set(names)) == 12
    assert ALL_NODES == tuple(names)
    assert DEFAULT_NODES == ("sequence", "selector", "invert", "le", "gt", "learn")
    assert all(t.semantics for t in (*NODE_TYPES, ACTION))


def docs_rows() -> list[list[str]]:
    """The rows of the docs' node table (a ``list-table``), cells joined into one line."""
    text = CONCEPTS.read_text()
    start = text.index(".. list-table:: Node types")
    body = text[start:].split("\n\n", 2)[1].split("\n\n")[0]
    rows: list[list[str]] = []
    for line in body.splitlines():
        if line.startswith("   * - "):
            rows.append([line[7:]])
        elif line.startswith("     - "):
            rows[-1].append(line[7:])
        else:
            rows[-1][-1] += " " + line.strip()
    return rows


def expected_row(t: NodeType) -> list[str]:
    children = {"condition": "feature, threshold"}.get(t.kind, str(t.arity))
    return [f"``{t.name}``", t.kind, children, "yes" if t.default else "no",
            t.semantics]


def test_docs_node_table_is_the_node_table():
    rows = docs_rows()
    want = [["node", "kind", "children", "default", "semantics"]]
    want += [expected_row(t) for t in (*NODE_TYPES, ACTION)]
    norm = [[re.sub(r"\s+", " ", cell) for cell in row] for row in rows]
    assert norm == want, "docs/concepts.rst's node table must list, row by row:\n" + "\n".join(
        " | ".join(row) for row in want)


def string_constants(source: str) -> list[str]:
    """The string constants of a module's code (docstrings left out)."""
    tree = ast.parse(source)
    docs = {id(node.body[0].value) for node in ast.walk(tree)
            if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef))
            and node.body and isinstance(node.body[0], ast.Expr)}
    return [node.value for node in ast.walk(tree) if isinstance(node, ast.Constant)
            and isinstance(node.value, str) and id(node) not in docs]


def test_no_module_but_the_table_names_a_node_type():
    """Consumers read rows, not names: only ``learn``, also a kind, may be spelled out."""
    names = {t.name for t in NODE_TYPES} - {"learn"}
    package = Path(__file__).resolve().parents[2] / "evorl_deap" / "bt"
    for path in sorted(package.glob("*.py")):
        if path.name != "nodes.py":
            found = sorted(names & set(string_constants(path.read_text())))
            assert not found, f"{path.name} names node types {found}; read NODE_TYPES instead"
