"""``parse_bt``: a tree's text back into a ``gp.PrimitiveTree``, without running any of it.

DEAP's ``PrimitiveTree.from_string`` hands every token its primitive set does not know to
``eval``, so a crafted ``best_tree.txt`` could run code when a run folder is loaded. This parser
reads the same text (``str(tree)``: ``name(child, child)``, terminals by name, thresholds as
numbers) with a grammar of four token kinds: a name of the pset, a numeric literal, a bracket,
a comma. Anything else is refused with a ``ValueError`` naming the token and its position.
Numbers are converted with ``float``/``int`` only after a regular expression has accepted them.
"""

from __future__ import annotations

import math
import re
from typing import Any

from deap import gp

__all__ = ["MAX_TREE_TEXT", "parse_bt"]

#: Longest tree text accepted (characters); the readable trees of a run are far shorter.
MAX_TREE_TEXT = 100_000

# Names are identifiers (a pset's feature names may be any); numbers are ASCII only.
_TOKEN = re.compile(
    r"\s*(?:(?P<name>[^\W\d]\w*)"
    r"|(?P<number>[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?(?![\w.]))"
    r"|(?P<punct>[(),]))"
)
_INT = re.compile(r"[+-]?[0-9]+")


def _tokens(text: str) -> list[tuple[str, str, int]]:
    """``(kind, token, position)`` triples; ``kind`` is ``name``, ``number`` or ``punct``."""
    out = []
    pos, n = 0, len(text)
    while True:
        while pos < n and text[pos].isspace():
            pos += 1
        if pos >= n:
            return out
        match = _TOKEN.match(text, pos)
        if match is None or match.end() == pos:
            bad = text[pos:pos + 20]
            raise ValueError(f"tree text: unexpected {bad!r} at position {pos}; a tree holds "
                             f"only node names, numbers, brackets and commas")
        kind = match.lastgroup
        out.append((kind, match.group(kind), match.start(kind)))
        pos = match.end()


def _number(token: str, pos: int, type_: Any) -> gp.Terminal:
    """A threshold-like terminal of ``type_`` (``float`` or ``int``) from a checked token."""
    if type_ is int:
        if not _INT.fullmatch(token):
            raise ValueError(f"tree text: {token!r} at position {pos} is not an integer")
        return gp.Terminal(int(token), False, int)
    if type_ is float:
        value = float(token)
        if not math.isfinite(value):
            raise ValueError(f"tree text: number {token!r} at position {pos} is not finite")
        return gp.Terminal(value, False, float)
    name = getattr(type_, "__name__", repr(type_))
    raise ValueError(f"tree text: number {token!r} at position {pos} where a node of type "
                     f"{name} is expected")


def parse_bt(text: str, pset: gp.PrimitiveSetTyped) -> gp.PrimitiveTree:
    """Parse ``text`` (as written by ``str(tree)``) into a tree of ``pset``.

    Only the pset's primitive and terminal names and numeric literals of the argument's type
    (``float`` or ``int``) are accepted; nothing is evaluated. ``parse_bt(str(tree), pset)``
    equals ``tree`` for every tree of ``pset``.

    :param text: the tree's text, e.g. ``"selector(le(x2, 0.05), a1)"``.
    :param pset: the primitive set the tree was built from.
    :raises ValueError: naming the offending token and its position (an unknown name, a
        character outside the grammar, a node of the wrong type, a wrong number of children,
        or text after a complete tree).
    :raises TypeError: if ``text`` is not a string or ``pset`` not a primitive set.
    """
    if not isinstance(text, str):
        raise TypeError(f"text must be a str; got {type(text).__name__}")
    if not isinstance(pset, gp.PrimitiveSetTyped):
        raise TypeError(f"pset must be a deap gp.PrimitiveSetTyped; got {type(pset).__name__}")
    if len(text) > MAX_TREE_TEXT:
        raise ValueError(f"tree text is {len(text):,} characters long; at most "
                         f"{MAX_TREE_TEXT:,} are accepted")
    tokens = _tokens(text)
    if not tokens:
        raise ValueError("tree text is empty")
    nodes: list[Any] = []
    stack: list[list] = []  # [primitive, index of the child being read]
    i, complete = 0, False
    while not complete:
        if i >= len(tokens):
            raise ValueError(f"tree text ends at position {len(text)} before the tree is "
                             f"complete")
        kind, token, pos = tokens[i]
        type_ = stack[-1][0].args[stack[-1][1]] if stack else pset.ret
        i += 1
        if kind == "punct":
            raise ValueError(f"tree text: {token!r} at position {pos} where a node is expected")
        if kind == "number":
            nodes.append(_number(token, pos, type_))
        else:
            node = _named(pset, token, pos, type_)
            nodes.append(node)
            if isinstance(node, gp.Primitive):
                _expect(tokens, i, "(", text, f"{token!r} needs its {node.arity} children in "
                        f"brackets")
                i += 1
                stack.append([node, 0])
                continue
            if i < len(tokens) and tokens[i][1] == "(":
                raise ValueError(f"tree text: {token!r} at position {pos} takes no children")
        # A node is complete: move to its next sibling, or close its parent(s).
        while stack:
            frame = stack[-1]
            frame[1] += 1
            if frame[1] < frame[0].arity:
                _expect(tokens, i, ",", text, f"{frame[0].name!r} takes {frame[0].arity} "
                        f"children")
                i += 1
                break
            _expect(tokens, i, ")", text, f"{frame[0].name!r} takes {frame[0].arity} children")
            i += 1
            stack.pop()
        complete = not stack
    if i < len(tokens):
        raise ValueError(f"tree text: {tokens[i][1]!r} at position {tokens[i][2]} follows a "
                         f"complete tree")
    return gp.PrimitiveTree(nodes)


def _named(pset: gp.PrimitiveSetTyped, token: str, pos: int, type_: Any):
    node = pset.mapping.get(token)
    if node is None:
        raise ValueError(f"tree text: unknown name {token!r} at position {pos}; allowed: "
                         f"{sorted(pset.mapping)} and numbers")
    if not (node.ret == type_ or (isinstance(node.ret, type) and isinstance(type_, type)
                                  and issubclass(node.ret, type_))):
        name = getattr(type_, "__name__", repr(type_))
        raise ValueError(f"tree text: {token!r} at position {pos} is not of the type {name} "
                         f"expected there")
    return node


def _expect(tokens: list, i: int, want: str, text: str, why: str) -> None:
    if i < len(tokens) and tokens[i][1] == want:
        return
    if i < len(tokens):
        got = f"{tokens[i][1]!r} at position {tokens[i][2]}"
    else:
        got = f"the end of the text at position {len(text)}"
    raise ValueError(f"tree text: expected {want!r} but found {got} ({why})")
