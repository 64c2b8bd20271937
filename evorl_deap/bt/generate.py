"""Random behaviour trees for a :func:`~evorl_deap.bt.make_pset` set: :func:`gen_bt`.

DEAP's typed generators raise ``IndexError`` whenever a type has no terminal at the depth
they reach (DEAP #7, #237, #579); our float thresholds have none by design. ``gen_bt`` fills
every slot itself: a ``Behaviour`` slot at the depth limit gets an action or ``learn``, a
condition's threshold is drawn after its feature, inside that feature's range, and rounded
to 4 significant digits so that ``str(tree)`` reads back exactly.
"""

from __future__ import annotations

import math
import random
from typing import Any

from deap import gp

from evorl_deap.bt.nodes import CONDITIONS
from evorl_deap.bt.pset import Behaviour, BTSpec, Feature, get_spec

__all__ = ["draw_threshold", "gen_bt", "make_threshold", "round_threshold"]

_SIG_DIGITS = 4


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
    """A threshold drawn uniformly inside ``feature``'s range (the union of all ranges when
    ``feature`` is ``None``: a lone float slot, e.g. from ``gp.mutUniform``)."""
    if feature is None:
        low = min(r[0] for r in spec.ranges)
        high = max(r[1] for r in spec.ranges)
    else:
        low, high = spec.ranges[feature]
    return round_threshold(rng.uniform(low, high), low, high, spec.discrete_obs)


def make_threshold(value: float) -> gp.Terminal:
    """The tree node of a threshold: a non-symbolic ``float`` terminal."""
    return gp.Terminal(float(value), False, float)


def _check_limit(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"{name} must be an integer >= 0; got {value!r}")
    return value


class _Parts:
    """The pset's nodes split by role, in the pset's registration order."""

    __slots__ = ("internal", "conditions", "structural", "leaves", "features", "spec")

    def __init__(self, pset: gp.PrimitiveSetTyped) -> None:
        self.spec = spec = get_spec(pset)
        names = [n for n in spec.nodes if n != "learn"]
        self.internal = [pset.mapping[n] for n in names]
        self.conditions = [pset.mapping[n] for n in names if n in CONDITIONS]
        self.structural = [pset.mapping[n] for n in names if n not in CONDITIONS]
        self.leaves = [pset.mapping[a] for a in spec.action_names]
        if "learn" in spec.nodes:
            self.leaves.append(pset.mapping["learn"])
        self.features = [pset.mapping[f] for f in spec.feature_names]


def _condition(parts: _Parts, prim: gp.Primitive, rng: Any) -> list:
    f = rng.randrange(len(parts.features))
    return [prim, parts.features[f], make_threshold(draw_threshold(parts.spec, f, rng))]


def _generate(parts: _Parts, min_: int, height: int, grow: bool, type_: Any, rng: Any) -> list:
    if type_ is Feature:
        return [rng.choice(parts.features)]
    if type_ is float:
        return [make_threshold(draw_threshold(parts.spec, None, rng))]
    if type_ is not Behaviour:
        raise ValueError(
            f"type_ must be None, Behaviour, Feature or float for a behaviour-tree pset; "
            f"got {type_!r}"
        )
    n_int, n_leaf = len(parts.internal), len(parts.leaves)
    expr: list = []
    stack = [0]
    while stack:
        depth = stack.pop()
        if depth >= height or n_int == 0:
            pick_leaf = True
        elif grow and depth >= min_:
            pick_leaf = rng.random() < n_leaf / (n_leaf + n_int)
        else:
            pick_leaf = False
        if pick_leaf:
            expr.append(rng.choice(parts.leaves))
            continue
        # Composites above min_ (and, in full trees, above the last internal level): a
        # condition ends its branch, and a tree that is one condition never acts.
        early = depth < min_ or (not grow and depth < height - 1)
        prim = rng.choice(parts.structural if early and parts.structural else parts.internal)
        if prim.name in CONDITIONS:
            expr.extend(_condition(parts, prim, rng))
        else:
            expr.append(prim)
            stack.extend([depth + 1] * prim.arity)
    return expr


def gen_bt(pset: gp.PrimitiveSetTyped, min_: int, max_: int, type_: Any = None) -> list:
    """Generate a random behaviour tree, half the time *grow* and half *full*.

    A drop-in for ``gp.genHalfAndHalf`` on a :func:`make_pset` set that never raises, also
    as ``expr=`` of ``gp.mutUniform`` (a lone ``Feature`` slot gets a random feature, a lone
    ``float`` slot a threshold from the union of all ranges; ``mut_bt`` keeps thresholds
    inside their own feature's range instead). Uses Python's ``random`` module.

    :param pset: a set made by :func:`make_pset`.
    :param min_: minimum height (root alone is height 0).
    :param max_: maximum height, ``>= min_``.
    :param type_: the root type; ``None`` for the pset's return type.
    :returns: the prefix list of nodes (wrap it in ``gp.PrimitiveTree`` or a creator class).
    """
    parts = _Parts(pset)
    _check_limit("min_", min_)
    _check_limit("max_", max_)
    if min_ > max_:
        raise ValueError(f"min_ must be <= max_; got min_={min_}, max_={max_}")
    grow = random.random() < 0.5
    height = random.randint(min_, max_)
    return _generate(parts, min_, height, grow, pset.ret if type_ is None else type_, random)
