"""Tree text is parsed, never evaluated (evorl_deap/bt/parse.py)."""

from __future__ import annotations

import random
import subprocess
import sys
import warnings

import gymnasium as gym
import pytest
from deap import gp
from hypothesis import given, settings
from hypothesis import strategies as st

import evorl_deap
from evorl_deap import compile_bt, gen_bt, make_pset, parse_bt
from evorl_deap.bt import ALL_NODES

from .payloads import tree_payload as payload

PAPER_ENVS = ("CartPole-v0", "Acrobot-v1", "MountainCar-v0")


def _pset(env_id: str, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return make_pset(gym.make(env_id), **kwargs)


PSETS = {env_id: _pset(env_id) for env_id in PAPER_ENVS}
PSETS["all-nodes"] = _pset("Acrobot-v1", nodes=ALL_NODES)


def _nodes(tree):
    return [(type(n).__name__, n.name, getattr(n, "value", None), n.ret) for n in tree]


@settings(max_examples=150, deadline=None)
@given(env=st.sampled_from(sorted(PSETS)), seed=st.integers(0, 2**32 - 1),
       depth=st.integers(1, 6))
def test_str_round_trips_for_generated_trees(env, seed, depth):
    pset = PSETS[env]
    random.seed(seed)
    tree = gp.PrimitiveTree(gen_bt(pset, 1, depth))
    parsed = parse_bt(str(tree), pset)
    assert str(parsed) == str(tree)
    assert _nodes(parsed) == _nodes(tree)


def test_payload_is_real_against_deap_and_refused_here(tmp_path):
    """The payload runs code through DEAP's from_string (in a child process), and parse_bt,
    compile_bt and load_policy's path refuse it without running anything."""
    pset = PSETS["CartPole-v0"]
    text = payload(tmp_path / "deap-ran")
    assert not any(c in text for c in " \t\n(),")
    probe = (
        "import sys, warnings, gymnasium as gym; warnings.simplefilter('ignore');"
        "from deap import gp; from evorl_deap import make_pset;"
        "ps = make_pset(gym.make('CartPole-v0'));"
        "exec('try:\\n gp.PrimitiveTree.from_string(sys.argv[1], ps)\\nexcept Exception: pass')"
    )
    subprocess.run([sys.executable, "-c", probe, text], check=True, timeout=120)
    assert (tmp_path / "deap-ran").exists()  # the payload class is real

    ours = payload(tmp_path / "ours-ran")
    type_before = vars(gp).get("type")
    for call in (lambda: parse_bt(ours, pset), lambda: compile_bt(ours, pset)):
        with pytest.raises(ValueError, match="position 0"):
            call()
    assert not (tmp_path / "ours-ran").exists()
    assert vars(gp).get("type") is type_before is None


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "empty"),
        ("a0 a1", "'a1' at position 3 follows a complete tree"),
        ("selector(a0)", "expected ',' but found ')' at position 11"),
        ("selector(a0, a1, a1)", "expected ')' but found ',' at position 15"),
        ("selector(a0, a1", "expected ')' but found the end of the text at position 15"),
        ("le(x0, x1)", "'x1' at position 7 is not of the type float"),
        ("le(0.5, x1)", "number '0.5' at position 3 where a node of type Feature"),
        ("foo", "unknown name 'foo' at position 0"),
        ("a0()", "'a0' at position 0 takes no children"),
        ("selector a0 a1", "expected '(' but found 'a0' at position 9"),
        ("le(x0, 1e999)", "'1e999' at position 7 is not finite"),
        ("le(x0, nan)", "unknown name 'nan' at position 7"),
        ("le(x0, '1')", "unexpected \"'1')\" at position 7"),
        ("le(x0, 0x10)", "unexpected '0x10)' at position 7"),
        ("__import__", "unknown name '__import__' at position 0"),
        ("selector(a0, a1);", "unexpected ';' at position 16"),
        ("le(x0, \u0661.5)", "unexpected '\u0661.5)' at position 7"),
        ("le(x0, 1.5.3)", "unexpected '1.5.3)' at position 7"),
    ],
)
def test_bad_text_is_one_value_error_naming_token_and_position(text, message):
    with pytest.raises(ValueError, match=_escape(message)):
        parse_bt(text, PSETS["CartPole-v0"])


def _escape(text: str) -> str:
    import re

    return re.escape(text)


def test_numbers_take_the_argument_type_and_formats_deap_writes():
    pset = PSETS["CartPole-v0"]
    for literal, value in (("-0.5", -0.5), ("1e-05", 1e-05), ("3", 3.0), (".25", 0.25),
                           ("+2.", 2.0)):
        tree = parse_bt(f"le(x1, {literal})", pset)
        assert tree[2].value == value and type(tree[2].value) is float and tree[2].ret is float


def test_bad_argument_types():
    with pytest.raises(TypeError, match="text must be a str"):
        parse_bt(b"a0", PSETS["CartPole-v0"])
    with pytest.raises(TypeError, match="pset must be"):
        parse_bt("a0", object())
    with pytest.raises(ValueError, match="at most 100,000"):
        parse_bt("a0" + " " * 100_000, PSETS["CartPole-v0"])


def test_unicode_feature_names_round_trip():
    import numpy as np
    from gymnasium import spaces

    pset = make_pset((spaces.Box(-1.0, 1.0, (2,), np.float32), spaces.Discrete(2)),
                     feature_names=["winkel", "\u00e9cart"])
    text = "selector(le(\u00e9cart, -0.5), a1)"
    assert str(parse_bt(text, pset)) == text


def test_deep_trees_parse_without_recursion():
    pset = PSETS["CartPole-v0"]
    text = "invert(" * 5000 + "a0" + ")" * 5000
    assert len(parse_bt(text, pset)) == 5001


def test_public_names():
    assert evorl_deap.parse_bt is parse_bt
    assert "parse_bt" in evorl_deap.__all__ and "parse_bt" in evorl_deap.bt.__all__
