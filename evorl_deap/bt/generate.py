"""Random behaviour trees for a :func:`~evorl_deap.bt.make_pset` set: :func:`gen_bt`.

DEAP's typed generators raise ``IndexError`` whenever a type has no terminal at the depth
they reach (DEAP #7, #237, #579); our float thresholds have none by design. ``gen_bt`` fills
every slot itself: a ``Behaviour`` slot at the depth limit gets an action or ``learn``, a
condition's threshold is drawn after its feature, inside that feature's range (peaked at its
middle), and rounded to 4 significant digits so that ``str(tree)`` reads back exactly.

The one idea a reader needs: every slot has a role (:data:`FREE`, :data:`INNER`,
:data:`WRAPPED`) that says which nodes may fill it without creating dead code, code that can
never change a decision (:func:`count_dead`). Generation and :mod:`~evorl_deap.bt.variation`
both respect it, so the search spends no evaluations on trees that differ only there.
"""

from __future__ import annotations

import math
import random
from typing import Any

from deap import gp

from evorl_deap.bt.nodes import CONDITIONS, DECORATORS, NODES, PARALLELS, NodeType
from evorl_deap.bt.pset import Behaviour, BTSpec, Feature, get_spec

__all__ = ["child_roles", "count_dead", "draw_threshold", "gen_bt", "make_threshold",
           "round_threshold", "row_of"]

_SIG_DIGITS = 4
_REDRAWS = 50


def round_threshold(value: float, low: float, high: float, integer: bool = False) -> float:
    """Round ``value`` to 4 significant digits (to an integer if ``integer``), inside
    ``[low, high]``, as a Python float whose ``repr`` reads back exactly."""
    if integer:
        value = float(round(value))
    elif value != 0.0 and math.isfinite(value):
        value = float(f"{value:.{_SIG_DIGITS}g}")
    value = float(value)
    if value < low:
        value = float(low)
    elif value > high:
        value = float(high)
    return value + 0.0  # no -0.0 in printed trees


def draw_threshold(spec: BTSpec, feature: int | None, rng: Any = random) -> float:
    """A threshold inside ``feature``'s range (the union of all ranges when ``feature`` is
    ``None``: a lone float slot, e.g. from ``gp.mutUniform``), drawn from a symmetric
    triangular density peaked at the range's middle.

    Ranges are wide on purpose (they bound every state the environment can reach), while the
    states a controller must tell apart lie mostly near the middle: CartPole's balancing pole
    keeps its angular velocity within about +-1 of a [-3.5, 3.5] range.
    """
    if feature is None:
        low = min(r[0] for r in spec.ranges)
        high = max(r[1] for r in spec.ranges)
    else:
        low, high = spec.ranges[feature]
    return round_threshold(rng.triangular(low, high), low, high, spec.discrete_obs)


def make_threshold(value: float) -> gp.Terminal:
    """The tree node of a threshold: a non-symbolic ``float`` terminal."""
    return gp.Terminal(float(value), False, float)


def _check_limit(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"{name} must be an integer >= 0; got {value!r}")
    return value


def row_of(node: Any) -> NodeType | None:
    """The node-table row of a tree node: its primitive, condition or ``learn`` row; ``None``
    for actions, features and thresholds."""
    return NODES.get(node.name)


class _Parts:
    """The pset's nodes split by role, in the pset's registration order."""

    __slots__ = ("internal", "conditions", "structural", "composites", "decorators", "leaves",
                 "features", "spec")

    def __init__(self, pset: gp.PrimitiveSetTyped) -> None:
        self.spec = spec = get_spec(pset)
        of: dict[str, list] = {"condition": [], "composite": [], "decorator": [], "learn": []}
        for name in spec.nodes:
            of[NODES[name].kind].append(pset.mapping[name])
        self.conditions = of["condition"]
        self.composites = of["composite"]
        self.decorators = of["decorator"]
        self.internal = [pset.mapping[n] for n in spec.nodes if NODES[n].args]
        self.structural = [p for p in self.internal if p.name not in CONDITIONS]
        self.leaves = [pset.mapping[a] for a in spec.action_names] + of["learn"]
        self.features = [pset.mapping[f] for f in spec.feature_names]


#: Slot roles. A ``FREE`` slot takes any node. An ``INNER`` slot (a non-last child of a
#: composite) must not hold an action or ``learn``: it would claim every tick and make its
#: later siblings dead code. A ``WRAPPED`` slot (a decorator's child) additionally takes no
#: decorator: ``invert(a1)`` acts exactly like ``a1``, ``invert(invert(c))`` like ``c``.
FREE, INNER, WRAPPED = 0, 1, 2


def child_roles(node: Any) -> list[int]:
    """The slot role of each ``Behaviour`` child of ``node``, left to right."""
    row = row_of(node)
    if row is None or row.kind not in ("composite", "decorator"):
        return []
    if row.kind == "decorator":
        return [WRAPPED]
    if row.ticks_all:
        # Every child is ticked: one bare action would claim every tick.
        return [INNER] * row.arity
    return [INNER] * (row.arity - 1) + [FREE]


def _always_claims(tree: Any, begin: int) -> tuple[bool, int]:
    """Whether the subtree at ``begin`` claims every tick (and where it ends)."""
    node = tree[begin]
    if node.arity == 0:
        return True, begin + 1
    if node.name in CONDITIONS:
        return False, begin + 3
    kids = []
    j = begin + 1
    for _ in range(node.arity):
        claims, j = _always_claims(tree, j)
        kids.append(claims)
    # A parallel ticks every child; otherwise only the first child is sure to be ticked.
    return (any(kids) if node.name in PARALLELS else kids[0]), j


def _can_claim(tree: Any, begin: int, end: int) -> bool:
    return any(tree[k].arity == 0 and tree[k].ret is Behaviour for k in range(begin, end))


def count_dead(tree: Any) -> int:
    """Nodes that can never change a decision: the later children of a composite after a
    child that claims every tick (in a parallel, also the children that hold no action),
    and a decorator whose child claims every tick.

    :param tree: a behaviour tree (prefix list) from a :func:`make_pset` set.
    :returns: the number of such nodes (0 for a tree without dead code).
    """
    dead = 0
    i = 0
    n = len(tree)
    while i < n:
        node = tree[i]
        if node.name in CONDITIONS:
            i += 3
            continue
        if node.arity and node.ret is Behaviour:
            parallel = node.name in PARALLELS
            j = i + 1
            claimed = False
            silent = 0  # parallel children before the claim that can only set a status
            for _ in range(node.arity):
                claims, end = _always_claims(tree, j)
                if claimed:
                    dead += end - j
                elif not claims and parallel and not _can_claim(tree, j, end):
                    silent += end - j
                claimed = claimed or claims
                j = end
            if claimed and parallel:
                dead += silent
            if claimed and node.name in DECORATORS:
                dead += 1
        i += 1
    return dead


def _has_condition_and_claim(expr: list) -> bool:
    return any(n.name in CONDITIONS for n in expr) and any(
        n.arity == 0 and n.ret is Behaviour for n in expr
    )


def _condition(parts: _Parts, prim: gp.Primitive, rng: Any) -> list:
    f = rng.randrange(len(parts.features))
    return [prim, parts.features[f], make_threshold(draw_threshold(parts.spec, f, rng))]


def _choices(parts: _Parts, role: int, room: int, depth: int, min_: int, grow: bool) -> list:
    """The nodes a slot may take, given the height left below it (``room``)."""
    structural = parts.composites if role == WRAPPED else parts.structural
    leaves = parts.leaves if role == FREE else []
    # A composite or decorator needs room for a condition below it (room >= 2), and a
    # condition needs room for its feature (room >= 1).
    if room >= 2 and structural and (depth < min_ or not grow):
        options = structural
    elif room >= 2:
        options = structural + parts.conditions + leaves
    elif room == 1:
        options = leaves if not grow and leaves else parts.conditions + leaves
    else:
        options = leaves
    return options or parts.leaves


def _generate(parts: _Parts, min_: int, height: int, grow: bool, type_: Any, rng: Any,
              role: int = FREE) -> list:
    if type_ is Feature:
        return [rng.choice(parts.features)]
    if type_ is float:
        return [make_threshold(draw_threshold(parts.spec, None, rng))]
    if type_ is not Behaviour:
        raise ValueError(
            f"type_ must be None, Behaviour, Feature or float for a behaviour-tree pset; "
            f"got {type_!r}"
        )
    expr: list = []
    stack = [(0, role)]
    while stack:
        depth, slot = stack.pop()
        options = _choices(parts, slot, height - depth, depth, min_, grow)
        prim = rng.choice(options)
        if prim.name in CONDITIONS:
            expr.extend(_condition(parts, prim, rng))
        elif prim.arity == 0:
            expr.append(prim)
        else:
            expr.append(prim)
            stack.extend((depth + 1, r) for r in reversed(child_roles(prim)))
    return expr


def gen_bt(pset: gp.PrimitiveSetTyped, min_: int, max_: int, type_: Any = None) -> list:
    """Generate a random behaviour tree, half the time *grow* and half *full*.

    A drop-in for ``gp.genHalfAndHalf`` on a :func:`make_pset` set that never raises, also
    as ``expr=`` of ``gp.mutUniform`` (a lone ``Feature`` slot gets a random feature, a lone
    ``float`` slot a threshold from the union of all ranges; ``mut_bt`` keeps thresholds
    inside their own feature's range instead). Uses Python's ``random`` module.

    Trees are generated without dead code (:func:`count_dead` is 0): no action or ``learn``
    as a non-last child of a composite, no decorator directly over an action, ``learn`` or
    another decorator. A behaviour tree needs height 2 to both test and act
    (``sequence(gt(x3, 0.0), a1)``), so when ``max_ >= 2`` the height is drawn from
    ``[max(min_, 2), max_]``, and a tree is redrawn (up to 50 times) until it holds at least one
    condition and one action or ``learn``.

    :param pset: a set made by :func:`make_pset`.
    :param min\\_: minimum height (root alone is height 0).
    :param max\\_: maximum height, ``>= min_``.
    :param type\\_: the root type; ``None`` for the pset's return type.
    :returns: the prefix list of nodes (wrap it in ``gp.PrimitiveTree`` or a creator class).
    """
    parts = _Parts(pset)
    _check_limit("min_", min_)
    _check_limit("max_", max_)
    if min_ > max_:
        raise ValueError(f"min_ must be <= max_; got min_={min_}, max_={max_}")
    type_ = pset.ret if type_ is None else type_
    low = max(min_, 2) if max_ >= 2 and type_ is Behaviour else min_
    for _ in range(_REDRAWS):
        grow = random.random() < 0.5
        height = random.randint(low, max_)
        expr = _generate(parts, min_, height, grow, type_, random)
        if type_ is not Behaviour or height < 2 or _has_condition_and_claim(expr):
            break
    return expr
