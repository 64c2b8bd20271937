"""The scalar face of a compiled tree: generated Python source, from the node table's rules.

A tick's decision is its first claim, and before a claim every status is SUCCESS or FAILURE
(only actions and ``learn`` run). So the scalar face is generated Python source in which a
condition is a comparison, an ordered composite (``sequence``, ``selector``) is nested ``if``
blocks, a parallel ticks its children one after another and joins their statuses, and an
action is a ``return``: no per-node calls. A subtree that cannot claim is one boolean
expression (its row's ``join`` as ``and`` / ``or``, ``negate`` as ``not``). Nesting is
bounded (deep subtrees move into helper functions), so trees far deeper than ``gp.compile``'s
~200-level limit compile.

The generated functions take the features' values as positional arguments and return an
action ``>= 0``, :data:`LEARN_CODE` for a ``learn`` claim, or :data:`FAIL_CODE` /
:data:`SUCCESS_CODE` for no claim.
"""

from __future__ import annotations

from evorl_deap.bt.nodes import ACTION, NODES, NodeType

__all__ = ["FAIL_CODE", "LEARN_CODE", "SUCCESS_CODE", "ParsedNode", "parse_program",
           "scalar_source"]

LEARN_CODE = -1
FAIL_CODE = -2
SUCCESS_CODE = -3
_MAX_DEPTH_PER_FUNCTION = 24
_MAX_EXPR_HEIGHT = 12


class ParsedNode:
    """A node of a flat program as a tree: its table row, children, payload, height, and
    whether it is ``pure`` (holds no action or ``learn``, so it cannot claim)."""

    __slots__ = ("type", "kids", "feature", "threshold", "action", "height", "pure")

    def __init__(self, type_: NodeType, kids: tuple = (), feature: int = -1,
                 threshold: float = 0.0, action: int = -1) -> None:
        self.type = type_
        self.kids = kids
        self.feature = feature
        self.threshold = threshold
        self.action = action
        self.height = 1 + max((k.height for k in kids), default=-1)
        self.pure = type_.kind == "condition" or (bool(kids) and all(k.pure for k in kids))

    @property
    def claims(self) -> bool:
        """Whether ticking this node claims the tick (an action or ``learn``)."""
        return self.type.kind in ("action", "learn")


def parse_program(program: tuple[tuple, ...]) -> ParsedNode:
    """The tree of a flat program (see :func:`~evorl_deap.bt.compile.decode_tree`)."""
    stack: list[ParsedNode] = []
    for op in reversed(program):
        name = op[0]
        if name == "a":
            stack.append(ParsedNode(ACTION, action=op[1]))
            continue
        t = NODES[name]
        if t.kind == "condition":
            stack.append(ParsedNode(t, feature=op[1], threshold=op[2]))
        else:
            kids = tuple(stack[-1:-t.arity - 1:-1]) if t.arity else ()
            if t.arity:
                del stack[-t.arity:]
            stack.append(ParsedNode(t, kids))
    return stack[0]


def _joiner(t: NodeType) -> str:
    return " and " if t.join == "all" else " or "


class _CodeGen:
    """Generates the scalar tick's source; see the module docstring."""

    def __init__(self, n_features: int) -> None:
        self.args = ", ".join(f"v{d}" for d in range(n_features))
        self.functions: list[list[str]] = []
        self.queue: list[tuple[int, ParsedNode]] = []
        self.temp = 0

    def expr(self, node: ParsedNode) -> str:
        t = node.type
        if t.kind == "condition":
            return f"v{node.feature} {t.op} {node.threshold!r}"
        # Without a claim below, children's statuses are pure functions of the observation,
        # so ticking all (parallel) or ticking again (repeat) equals short-circuit logic.
        parts = [self.expr(k) for k in node.kids]
        joined = parts[0] if len(parts) == 1 else "(" + _joiner(t).join(parts) + ")"
        return f"(not {joined})" if t.negate else joined

    def function(self, root: ParsedNode) -> int:
        fid = len(self.functions)
        self.functions.append([])
        self.queue.append((fid, root))
        return fid

    def build(self, root: ParsedNode) -> str:
        self.function(root)
        while self.queue:
            fid, node = self.queue.pop(0)
            lines = [f"def _f{fid}({self.args}):"]
            need = fid != 0
            lines += self.stmt(node, 1, 0, need)
            lines.append(f"    return {SUCCESS_CODE} if s else {FAIL_CODE}" if need
                         else f"    return {FAIL_CODE}")
            self.functions[fid] = lines
        return "\n".join(line for fn in self.functions for line in fn) + "\n"

    def stmt(self, node: ParsedNode, ind: int, depth: int, need: bool) -> list[str]:
        """Lines ticking ``node``; if ``need``, they leave its status in ``s``."""
        pad = "    " * ind
        if node.pure and node.height <= _MAX_EXPR_HEIGHT:
            return [f"{pad}s = {self.expr(node)}"] if need else []
        t = node.type
        if t.kind == "action":
            return [f"{pad}return {node.action}"]
        if t.kind == "learn":
            return [f"{pad}return {LEARN_CODE}"]
        if depth >= _MAX_DEPTH_PER_FUNCTION:
            fid = self.function(node)
            lines = [f"{pad}r = _f{fid}({self.args})", f"{pad}if r > {FAIL_CODE}:",
                     f"{pad}    return r"]
            if need:
                lines.append(f"{pad}s = r == {SUCCESS_CODE}")
            return lines
        if t.arity == 1:
            lines = self.stmt(node.kids[0], ind, depth + 1, need)
        elif t.ticks_all:
            lines = self.parallel(node, ind, depth, need)
        else:
            lines = self.chain(node.kids, t.join == "all", ind, depth, need)
        if need and t.negate:
            lines.append(f"{pad}s = not s")
        return lines

    def parallel(self, node: ParsedNode, ind: int, depth: int, need: bool) -> list[str]:
        """Every child ticked in order; their statuses joined into ``s``."""
        pad = "    " * ind
        temps = []
        lines: list[str] = []
        for kid in node.kids[:-1]:
            temp = f"t{self.temp}"
            self.temp += 1
            lines += self.stmt(kid, ind, depth + 1, True)
            lines.append(f"{pad}{temp} = s")
            temps.append(temp)
        lines += self.stmt(node.kids[-1], ind, depth + 1, True)
        if need:
            lines.append(f"{pad}s = {_joiner(node.type).join(temps + ['s'])}")
        return lines

    def chain(self, kids: tuple, is_all: bool, ind: int, depth: int, need: bool) -> list[str]:
        """Children ticked in order while their status leaves the outcome open."""
        pad = "    " * ind
        first, rest = kids[0], kids[1:]
        if not rest:
            return self.stmt(first, ind, depth + 1, need)
        inner = self.chain(rest, is_all, ind + 1, depth + 1, need)
        if not inner:
            inner = [f"{pad}    pass"]
        if first.pure and first.height <= _MAX_EXPR_HEIGHT:
            test = self.expr(first)
            if need:
                return [f"{pad}s = {test}", f"{pad}if {'s' if is_all else 'not s'}:"] + inner
            return [f"{pad}if {test if is_all else f'not ({test})'}:"] + inner
        lines = self.stmt(first, ind, depth + 1, True)
        return lines + [f"{pad}if {'s' if is_all else 'not s'}:"] + inner


def scalar_source(root: ParsedNode, n_features: int) -> str:
    """Source of the functions ``_f0``, ``_f1``, ...; ``_f0(*values)`` ticks ``root``."""
    return _CodeGen(n_features).build(root)
