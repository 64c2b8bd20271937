"""Human-readable views of a behaviour tree: indented text and Graphviz DOT.

Both walk the tree's flat program without recursion, so trees of any depth render. Each
node reads as its row's ``label`` in the node table: conditions as comparisons in the
feature's own units (``x2 > 0.0``), everything else by name.
"""

from __future__ import annotations

from typing import Any

from deap import gp

from evorl_deap.bt.compile import decode_tree
from evorl_deap.bt.nodes import ACTION, NODES
from evorl_deap.bt.pset import get_spec

__all__ = ["render"]

_FORMATS = ("text", "dot")
_SHAPES = {"composite": "box", "decorator": "box", "condition": "ellipse",
           "action": "box, style=rounded", "learn": "box, style=\"rounded,dashed\""}


def _labels(program: tuple[tuple, ...], names: tuple[str, ...]) -> list[tuple[str, str, int]]:
    """(label, kind, children) per node in prefix order."""
    out = []
    for op in program:
        if op[0] == "a":
            out.append((ACTION.label.format(action=op[1]), ACTION.kind, 0))
            continue
        row = NODES[op[0]]
        if row.kind == "condition":
            label = row.label.format(name=row.name, feature=names[op[1]], threshold=repr(op[2]))
        else:
            label = row.label.format(name=row.name)
        out.append((label, row.kind, row.arity))
    return out


def _text(labels: list[tuple[str, str, int]], indent: str) -> str:
    lines = []
    stack = [0]
    for label, _, arity in labels:
        depth = stack.pop()
        lines.append(indent * depth + label)
        stack.extend([depth + 1] * arity)
    return "\n".join(lines)


def _dot(labels: list[tuple[str, str, int]]) -> str:
    lines = ["digraph instinct {", "  node [fontname=\"Helvetica\"];"]
    parents: list[int] = []
    for i, (label, kind, arity) in enumerate(labels):
        text = label.replace("\\", "\\\\").replace('"', '\\"')
        lines.append(f"  n{i} [label=\"{text}\", shape={_SHAPES[kind]}];")
        if parents:
            lines.append(f"  n{parents.pop()} -> n{i};")
        parents.extend([i] * arity)
    lines.append("}")
    return "\n".join(lines)


def render(tree: Any, pset: gp.PrimitiveSetTyped, fmt: str = "text", *,
           indent: str = "  ") -> str:
    """Render a behaviour tree of ``pset``.

    :param tree: a ``gp.PrimitiveTree`` (or its text).
    :param pset: the set made by :func:`~evorl_deap.bt.make_pset`.
    :param fmt: ``"text"`` for an indented tree, one node per line, or ``"dot"`` for
        Graphviz DOT source.
    :param indent: the text format's indent per level.
    """
    if fmt not in _FORMATS:
        raise ValueError(f"fmt must be one of {list(_FORMATS)}; got {fmt!r}")
    labels = _labels(decode_tree(tree, pset), get_spec(pset).feature_names)
    return _text(labels, indent) if fmt == "text" else _dot(labels)
