"""Human-readable views of a behaviour tree: indented text and Graphviz DOT.

Both walk the tree's flat program without recursion, so trees of any depth render.
Conditions read as comparisons in the feature's own units (``x2 > 0.0``).
"""

from __future__ import annotations

from typing import Any

from deap import gp

from evorl_deap.bt.compile import decode_tree
from evorl_deap.bt.nodes import CONDITIONS
from evorl_deap.bt.pset import ARITY, get_spec

__all__ = ["render"]

_FORMATS = ("text", "dot")
_SYMBOL = {"le": "<=", "gt": ">"}


def _labels(program: tuple[tuple, ...], names: tuple[str, ...]) -> list[tuple[str, str, int]]:
    """(label, role, arity) per node in prefix order."""
    out = []
    for op in program:
        kind = op[0]
        if kind in CONDITIONS:
            out.append((f"{names[op[1]]} {_SYMBOL[kind]} {op[2]!r}", "condition", 0))
        elif kind == "a":
            out.append((f"a{op[1]}", "action", 0))
        elif kind == "learn":
            out.append(("learn", "learn", 0))
        else:
            out.append((kind, "composite", ARITY[kind]))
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
    shapes = {"composite": "box", "condition": "ellipse", "action": "box, style=rounded",
              "learn": "box, style=\"rounded,dashed\""}
    lines = ["digraph instinct {", "  node [fontname=\"Helvetica\"];"]
    parents: list[int] = []
    for i, (label, role, arity) in enumerate(labels):
        text = label.replace("\\", "\\\\").replace('"', '\\"')
        lines.append(f"  n{i} [label=\"{text}\", shape={shapes[role]}];")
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
