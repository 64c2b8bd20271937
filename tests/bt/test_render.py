"""render: indented text and DOT (evorl_deap/bt/render.py)."""

from __future__ import annotations

import pytest
from deap import gp

from evorl_deap.bt import render


def test_text(cart_pset):
    tree = gp.PrimitiveTree.from_string("selector(sequence(gt(x2, 0.0), a1), a0)", cart_pset)
    assert render(tree, cart_pset) == "selector\n  sequence\n    x2 > 0.0\n    a1\n  a0"
    assert render(tree, cart_pset, indent="| ").splitlines()[2] == "| | x2 > 0.0"


def test_dot(cart_pset):
    tree = gp.PrimitiveTree.from_string("selector(sequence(le(x2, -0.5), learn), a0)",
                                        cart_pset)
    dot = render(tree, cart_pset, fmt="dot")
    assert dot.startswith("digraph instinct {") and dot.endswith("}")
    for line in ('n2 [label="x2 <= -0.5"', "n0 -> n1;", "n1 -> n2;", "n1 -> n3;", "n0 -> n4;"):
        assert line in dot
    assert dot.count("->") == 4


def test_deep_tree_renders(cart_pset):
    text = "a1"
    for _ in range(600):
        text = f"invert({text})"
    lines = render(text, cart_pset).splitlines()
    assert len(lines) == 601 and lines[-1] == "  " * 600 + "a1"


def test_bad_format_and_tree(cart_pset, full_pset):
    with pytest.raises(ValueError, match="fmt"):
        render("a0", cart_pset, fmt="svg")
    with pytest.raises(ValueError, match="another pset"):
        render(gp.PrimitiveTree.from_string("a2", full_pset), cart_pset)
