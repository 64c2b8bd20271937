"""render: indented text, DOT, PNG and SVG, and the pictures' layout (evorl_deap/bt/render.py)."""

from __future__ import annotations

import random

import pytest
from deap import gp
from hypothesis import given, settings
from hypothesis import strategies as st

from evorl_deap.bt import decode_tree, gen_bt, get_spec, render
from evorl_deap.bt.render import layout, node_labels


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
        render("a0", cart_pset, fmt="pdf")
    with pytest.raises(ValueError, match="another pset"):
        render(gp.PrimitiveTree.from_string("a2", full_pset), cart_pset)


TREE = "selector(sequence(gt(x2, 0.0), a1), selector(le(x3, -0.5), sequence(learn, a0)))"


def test_png_is_a_picture_drawn_without_graphviz(cart_pset):
    png = render(TREE, cart_pset, fmt="png")
    assert isinstance(png, bytes) and png[:8] == b"\x89PNG\r\n\x1a\n"
    assert render(TREE, cart_pset, fmt="png") == png  # no time stamp: same tree, same bytes


def test_svg_holds_every_label_as_text(cart_pset):
    svg = render(TREE, cart_pset, fmt="svg")
    assert isinstance(svg, str) and "<svg" in svg
    for label in ("selector", "sequence", "x2 &gt; 0.0", "x3 &lt;= -0.5", "learn", "a0", "a1"):
        assert label in svg, label
    assert render(TREE, cart_pset, fmt="svg") == svg


def test_layout_table(cart_pset):
    labels = node_labels(decode_tree(TREE, cart_pset), get_spec(cart_pset).feature_names)
    x, depth, parent = layout(labels)
    # prefix order: selector, sequence, x2>0, a1, selector, x3<=-0.5, sequence, learn, a0
    assert depth == [0, 1, 2, 2, 1, 2, 2, 3, 3]
    assert parent == [-1, 0, 1, 1, 0, 4, 4, 6, 6]
    assert x == [1.625, 0.5, 0.0, 1.0, 2.75, 2.0, 3.5, 3.0, 4.0]


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), depth=st.integers(1, 6))
def test_layout_never_overlaps_and_centres_parents(cart_pset, seed, depth):
    random.seed(seed)
    tree = gen_bt(cart_pset, 1, depth)
    labels = node_labels(decode_tree(tree, cart_pset), get_spec(cart_pset).feature_names)
    x, d, parent = layout(labels)
    for level in set(d):
        row = sorted(x[i] for i in range(len(x)) if d[i] == level)
        assert all(b - a >= 0.5 for a, b in zip(row, row[1:]))
    kids = {}
    for i, p in enumerate(parent):
        if p >= 0:
            kids.setdefault(p, []).append(i)
    for p, cs in kids.items():
        assert [x[c] for c in cs] == sorted(x[c] for c in cs)
        assert x[p] == (x[cs[0]] + x[cs[-1]]) / 2


def test_a_deep_tree_is_drawn_smaller_not_cut(cart_pset):
    text = "a1"
    for _ in range(300):
        text = f"invert({text})"
    assert render(text, cart_pset, fmt="png")[:8] == b"\x89PNG\r\n\x1a\n"
