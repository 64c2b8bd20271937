"""Human-readable views of a behaviour tree: indented text, Graphviz DOT, and PNG or SVG.

All walk the tree's flat program without recursion, so trees of any depth render. Each
node reads as its row's ``label`` in the node table: conditions as comparisons in the
feature's own units (``x2 > 0.0``), everything else by name. The pictures are
drawn with matplotlib (no system Graphviz needed) on our own tidy layout: leaves one unit
apart from left to right, each parent centred over its first and last child.
"""

from __future__ import annotations

from typing import Any

from deap import gp

from evorl_deap.bt.compile import decode_tree
from evorl_deap.bt.nodes import ACTION, NODES
from evorl_deap.bt.pset import get_spec

__all__ = ["render"]

_FORMATS = ("text", "dot", "png", "svg")
#: Largest picture side, in inches: bigger trees are drawn smaller, not cut.
_MAX_INCHES = 40.0
_STYLE = {
    "composite": {"boxstyle": "square,pad=0.3", "fc": "#e8e8e8", "ls": "-"},
    "decorator": {"boxstyle": "square,pad=0.3", "fc": "#f4f4f4", "ls": "-"},
    "condition": {"boxstyle": "round,pad=0.3", "fc": "#dbe9f6", "ls": "-"},
    "action": {"boxstyle": "round4,pad=0.3", "fc": "#d9f0d3", "ls": "-"},
    "learn": {"boxstyle": "round4,pad=0.3", "fc": "#fde2c8", "ls": "--"},
}
_SHAPES = {"composite": "box", "decorator": "box", "condition": "ellipse",
           "action": "box, style=rounded", "learn": "box, style=\"rounded,dashed\""}


def node_labels(program: tuple[tuple, ...], names: tuple[str, ...]) -> list[tuple[str, str, int]]:
    """(label, kind, arity) per node in prefix order; ``kind`` is the node table's."""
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
    for i, (label, role, arity) in enumerate(labels):
        text = label.replace("\\", "\\\\").replace('"', '\\"')
        lines.append(f"  n{i} [label=\"{text}\", shape={_SHAPES[role]}];")
        if parents:
            lines.append(f"  n{parents.pop()} -> n{i};")
        parents.extend([i] * arity)
    lines.append("}")
    return "\n".join(lines)


def layout(labels: list[tuple[str, str, int]]) -> tuple[list[float], list[int], list[int]]:
    """``(x, depth, parent)`` per node in prefix order (``parent`` -1 for the root).

    Leaves sit at 0, 1, 2, ... from left to right; a parent at the middle of its first and
    last child. No edges cross and no two nodes of one depth overlap.
    """
    n = len(labels)
    parent = [-1] * n
    depth = [0] * n
    children: list[list[int]] = [[] for _ in range(n)]
    open_slots: list[int] = []
    for i, (_, _, arity) in enumerate(labels):
        if open_slots:
            parent[i] = open_slots.pop()
            depth[i] = depth[parent[i]] + 1
            children[parent[i]].append(i)
        open_slots.extend([i] * arity)
    x = [0.0] * n
    leaves = 0
    for i in range(n):
        if not children[i]:
            x[i] = float(leaves)
            leaves += 1
    for i in reversed(range(n)):  # children follow their parent in prefix order
        if children[i]:
            x[i] = (x[children[i][0]] + x[children[i][-1]]) / 2.0
    return x, depth, parent


def _picture(labels: list[tuple[str, str, int]], fmt: str) -> bytes | str:
    import io

    try:
        import matplotlib
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise ImportError(f"render(fmt={fmt!r}) draws with matplotlib: "
                          f"pip install 'evorl-deap[plots]'") from exc

    x, depth, parent = layout(labels)
    width = max(x) + 1.0
    height = max(depth) + 1.0
    longest = max(len(label) for label, _, _ in labels)
    size = (max(2.0, width * max(1.2, 0.11 * longest)), max(1.5, height * 0.8))
    shrink = min(1.0, _MAX_INCHES / size[0], _MAX_INCHES / size[1])
    fig = Figure(figsize=(size[0] * shrink, size[1] * shrink))
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_axis_off()
    ax.set_xlim(-0.6, width - 0.4)
    ax.set_ylim(-(height - 0.5), 0.5)
    for i, p in enumerate(parent):
        if p >= 0:
            ax.plot([x[p], x[i]], [-depth[p], -depth[i]], color="#555555", lw=0.8, zorder=1)
    for i, (label, role, _) in enumerate(labels):
        style = _STYLE[role]
        ax.text(x[i], -depth[i], label, ha="center", va="center", fontsize=9 * shrink,
                family="DejaVu Sans", zorder=2,
                bbox={"boxstyle": style["boxstyle"], "fc": style["fc"], "ec": "#333333",
                      "ls": style["ls"], "lw": 0.8})
    buf = io.BytesIO()
    metadata = {"Date": None} if fmt == "svg" else {"Software": None}
    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "evorl-deap"}):
        fig.savefig(buf, format=fmt, metadata=metadata)  # SVG labels stay searchable text
    data = buf.getvalue()
    return data.decode("utf-8") if fmt == "svg" else data


def render(tree: Any, pset: gp.PrimitiveSetTyped, fmt: str = "text", *,
           indent: str = "  ") -> str | bytes:
    """Render a behaviour tree of ``pset``.

    :param tree: a ``gp.PrimitiveTree`` (or its text).
    :param pset: the set made by :func:`~evorl_deap.bt.make_pset`.
    :param fmt: ``"text"`` for an indented tree, one node per line; ``"dot"`` for Graphviz
        DOT source; ``"svg"`` (text) or ``"png"`` (bytes) for a picture drawn with
        matplotlib (the ``plots`` extra; no Graphviz needed).
    :param indent: the text format's indent per level.
    :returns: ``str``, or ``bytes`` for ``"png"`` (write it with ``Path.write_bytes``).
    """
    if fmt not in _FORMATS:
        raise ValueError(f"fmt must be one of {list(_FORMATS)}; got {fmt!r}")
    labels = node_labels(decode_tree(tree, pset), get_spec(pset).feature_names)
    if fmt == "text":
        return _text(labels, indent)
    if fmt == "dot":
        return _dot(labels)
    return _picture(labels, fmt)
