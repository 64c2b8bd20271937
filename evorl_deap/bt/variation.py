"""Behaviour-tree-aware variation: :func:`cx_bt` and :func:`mut_bt`.

Both work in place on the tree's list slice, so whatever else the individual carries
(``.fitness``, ``.learned`` with big arrays) is never copied; DEAP's ``gp.staticLimit``
deep-copies every argument instead. Limits are enforced by construction: a change that would
break ``max_height`` or ``max_size`` is redrawn a few times and otherwise not made, so a tree
never grows past the limits and is never reverted to a copy.

Only whole ``Behaviour`` subtrees are exchanged or replaced, so a condition always keeps its
feature and threshold together and every threshold stays inside its feature's range. All
randomness comes from Python's ``random`` module, over lists in tree order (never set or dict
order; DEAP #177).
"""

from __future__ import annotations

import random
from collections.abc import Mapping
from typing import Any

from deap import gp

from evorl_deap.bt.generate import (
    FREE,
    _always_claims,
    _check_limit,
    _generate,
    _Parts,
    child_roles,
    count_dead,
    make_threshold,
    round_threshold,
)
from evorl_deap.bt.nodes import CONDITIONS
from evorl_deap.bt.pset import Behaviour

__all__ = ["MUTATIONS", "cx_bt", "mut_bt", "slot_roles", "tree_height"]

#: The mutation operators of :func:`mut_bt`, in the order their weights are read.
MUTATIONS: tuple[str, ...] = ("subtree", "node", "shrink", "insert", "threshold", "action")
_SCALE_DECADES = 2.0
_DEFAULT_WEIGHTS = {"subtree": 1.0, "node": 1.0, "shrink": 1.0, "insert": 1.0,
                    "threshold": 2.0, "action": 1.0}


def tree_height(tree: Any) -> int:
    """Height of a prefix list (root alone: 0), without recursion."""
    stack = [0]
    height = 0
    for node in tree:
        depth = stack.pop()
        if depth > height:
            height = depth
        stack.extend([depth + 1] * node.arity)
    return height


def _end(tree: Any, begin: int) -> int:
    total = tree[begin].arity
    end = begin + 1
    while total > 0:
        total += tree[end].arity - 1
        end += 1
    return end


def slot_roles(tree: Any) -> list[int]:
    """The slot role (:data:`~evorl_deap.bt.generate.FREE`, ``INNER`` or ``WRAPPED``) of
    every node of a prefix list; ``Feature`` and threshold slots count as ``FREE``."""
    roles = [FREE] * len(tree)
    pending: list[list[int]] = []
    for i, node in enumerate(tree):
        if pending:
            kids = pending[-1]
            roles[i] = kids.pop(0)
            if not kids:
                pending.pop()
        if node.arity:
            kids = child_roles(node) if node.ret is Behaviour and node.name not in CONDITIONS \
                else [FREE] * node.arity
            pending.append(kids)
    return roles


def _check_limits(max_height: Any, max_size: Any) -> None:
    _check_limit("max_height", max_height)
    if max_size is not None and (
        isinstance(max_size, bool) or not isinstance(max_size, int) or max_size < 1
    ):
        raise ValueError(f"max_size must be None or an integer >= 1; got {max_size!r}")


def _fits(tree: list, max_height: int, max_size: int | None) -> bool:
    return (max_size is None or len(tree) <= max_size) and tree_height(tree) <= max_height


def _points(tree: Any, include_root: bool) -> tuple[list[int], list[int]]:
    """Indices of Behaviour subtrees: (BT leaves: actions, learn, conditions; internal)."""
    leaves, internal = [], []
    for i in range(0 if include_root else 1, len(tree)):
        node = tree[i]
        if node.ret is not Behaviour:
            continue
        if node.arity == 0 or node.name in CONDITIONS:
            leaves.append(i)
        else:
            internal.append(i)
    return leaves, internal


def _pick(leaves: list[int], internal: list[int], termpb: float | None) -> int | None:
    if termpb is not None and leaves and internal:
        return random.choice(leaves if random.random() < termpb else internal)
    both = sorted(leaves + internal)
    return random.choice(both) if both else None


def cx_bt(
    ind1: Any,
    ind2: Any,
    *,
    termpb: float | None = None,
    max_height: int = 17,
    max_size: int | None = None,
    tries: int = 10,
) -> tuple[Any, Any]:
    """Typed one-point crossover of two behaviour trees, in place.

    Swaps a random ``Behaviour`` subtree (never the root) of each parent. Redraws the pair up
    to ``tries`` times while a child would break the limits or hold more dead code
    (:func:`~evorl_deap.bt.generate.count_dead`) than its parent; if none fits, both stay as
    they are.

    :param ind1: first tree (a ``gp.PrimitiveTree`` individual).
    :param ind2: second tree.
    :param termpb: ``None`` for uniform points; else the probability of picking a BT leaf
        (action, ``learn`` or condition) rather than a composite, like DEAP's
        ``cxOnePointLeafBiased``.
    :param max_height: the children's maximum height.
    :param max_size: the children's maximum number of nodes, or ``None``.
    :param tries: draws before giving up.
    :returns: ``(ind1, ind2)``.
    """
    _check_limits(max_height, max_size)
    if termpb is not None and not 0.0 <= termpb <= 1.0:
        raise ValueError(f"termpb must be None or in [0, 1]; got {termpb!r}")
    if isinstance(tries, bool) or not isinstance(tries, int) or tries < 1:
        raise ValueError(f"tries must be an integer >= 1; got {tries!r}")
    l1, n1 = _points(ind1, False)
    l2, n2 = _points(ind2, False)
    dead1, dead2 = count_dead(ind1), count_dead(ind2)
    for _ in range(tries):
        i = _pick(l1, n1, termpb)
        j = _pick(l2, n2, termpb)
        if i is None or j is None:
            return ind1, ind2
        e1, e2 = _end(ind1, i), _end(ind2, j)
        sub1, sub2 = list(ind1[i:e1]), list(ind2[j:e2])
        child1 = list(ind1[:i]) + sub2 + list(ind1[e1:])
        child2 = list(ind2[:j]) + sub1 + list(ind2[e2:])
        if (_fits(child1, max_height, max_size) and _fits(child2, max_height, max_size)
                and count_dead(child1) <= dead1 and count_dead(child2) <= dead2):
            ind1[i:e1] = sub2
            ind2[j:e2] = sub1
            break
    return ind1, ind2


def _perturb(parts: _Parts, feature: int, value: float, sigma: float) -> float:
    low, high = parts.spec.ranges[feature]
    # A log-uniform scale: coarse moves find the region, fine ones tune inside it.
    scale = sigma * 10.0 ** random.uniform(-_SCALE_DECADES, 0.0)
    step = random.gauss(0.0, scale * (high - low))
    if parts.spec.discrete_obs and abs(step) < 1.0:
        step = 1.0 if step >= 0 else -1.0
    return round_threshold(value + step, low, high, parts.spec.discrete_obs)


def _rescale(parts: _Parts, old: int, new: int, value: float) -> float:
    """Move a threshold to the same relative place in another feature's range."""
    lo0, hi0 = parts.spec.ranges[old]
    lo1, hi1 = parts.spec.ranges[new]
    rel = (value - lo0) / (hi0 - lo0) if hi0 > lo0 else 0.5
    return round_threshold(lo1 + rel * (hi1 - lo1), lo1, hi1, parts.spec.discrete_obs)


class _Mutator:
    """Proposals ``(begin, end, new_nodes)`` for each operator, or ``None`` if none applies."""

    def __init__(self, ind: Any, pset: gp.PrimitiveSetTyped, sigma: float,
                 subtree_height: int) -> None:
        self.ind = ind
        self.pset = pset
        self.parts = _Parts(pset)
        self.sigma = sigma
        self.subtree_height = subtree_height
        self.leaves, self.internal = _points(ind, True)
        self.roles = slot_roles(ind)
        self.conds = [i for i in self.leaves if ind[i].name in CONDITIONS]
        self.acts = [i for i in self.leaves if ind[i].arity == 0]

    def subtree(self) -> tuple | None:
        i = random.choice(sorted(self.leaves + self.internal))
        role = self.roles[i]
        low = 0 if role == FREE else min(1, self.subtree_height)
        new = _generate(self.parts, 0, random.randint(low, self.subtree_height),
                        random.random() < 0.5, Behaviour, random, role)
        return i, _end(self.ind, i), new

    def node(self) -> tuple | None:
        ind, parts = self.ind, self.parts
        options = []
        for i in sorted(self.internal + self.conds + self.acts):
            node = ind[i]
            if node.name in CONDITIONS:
                options.append(i)
            elif node.arity == 0:
                if len(parts.leaves) > 1:
                    options.append(i)
            elif self._same_arity(node):
                options.append(i)
        if not options:
            return None
        i = random.choice(options)
        node = ind[i]
        if node.name in CONDITIONS:
            other = [p for p in parts.conditions if p.name != node.name]
            if other and (len(parts.features) == 1 or random.random() < 0.5):
                return i, i + 3, [other[0], ind[i + 1], ind[i + 2]]
            if len(parts.features) == 1:
                return None
            old = parts.spec.feature_names.index(ind[i + 1].name)
            new = random.choice([d for d in range(len(parts.features)) if d != old])
            value = _rescale(parts, old, new, ind[i + 2].value)
            return i, i + 3, [node, parts.features[new], make_threshold(value)]
        if node.arity == 0:
            return i, i + 1, [random.choice([t for t in parts.leaves if t.name != node.name])]
        end = _end(ind, i)
        return i, end, [random.choice(self._same_arity(node))] + list(ind[i + 1:end])

    def _same_arity(self, node: Any) -> list:
        """The pset's other composites and decorators with ``node``'s arity."""
        return [p for p in self.parts.structural if p.name != node.name and p.arity == node.arity]

    def shrink(self) -> tuple | None:
        ind = self.ind
        if not self.internal:
            return None
        i = random.choice(self.internal)
        kids, j = [], i + 1
        for _ in range(ind[i].arity):
            end = _end(ind, j)
            kids.append((j, end))
            j = end
        j, end = random.choice(kids)
        return i, _end(ind, i), list(ind[j:end])

    def insert(self) -> tuple | None:
        parts = self.parts
        wrappers = parts.structural
        if not wrappers:
            return None
        i = random.choice(sorted(self.leaves + self.internal))
        end = _end(self.ind, i)
        prim = random.choice(wrappers)
        roles = child_roles(prim)
        claims = _always_claims(self.ind, i)[0]
        # An always-claiming subtree goes last (or under no decorator): no dead code.
        slots = [k for k, r in enumerate(roles) if r == FREE or not claims]
        if not slots:
            return None
        slot = random.choice(slots)
        new = [prim]
        for k, role in enumerate(roles):
            if k == slot:
                new.extend(self.ind[i:end])
            else:
                low = 0 if role == FREE else 1
                height = random.randint(low, 1)
                new.extend(_generate(parts, 0, height, True, Behaviour, random, role))
        return i, end, new

    def threshold(self) -> tuple | None:
        if not self.conds:
            return None
        i = random.choice(self.conds)
        feature = self.parts.spec.feature_names.index(self.ind[i + 1].name)
        value = _perturb(self.parts, feature, self.ind[i + 2].value, self.sigma)
        return i + 2, i + 3, [make_threshold(value)]

    def action(self) -> tuple | None:
        if not self.acts or len(self.parts.leaves) < 2:
            return None
        i = random.choice(self.acts)
        name = self.ind[i].name
        return i, i + 1, [random.choice([t for t in self.parts.leaves if t.name != name])]


def mut_bt(
    ind: Any,
    pset: gp.PrimitiveSetTyped,
    *,
    weights: Mapping[str, float] | None = None,
    sigma: float = 0.1,
    subtree_height: int = 2,
    max_height: int = 17,
    max_size: int | None = None,
    tries: int = 10,
) -> tuple[Any]:
    """Mutate a behaviour tree in place with one operator drawn by ``weights``.

    Operators (:data:`MUTATIONS`): ``subtree`` replaces a random subtree with a new one of
    height <= ``subtree_height``; ``node`` swaps one node for another of the same role and
    arity (a composite, ``le``/``gt``, a condition's feature with its threshold moved to the
    same relative place in the new range, or an action); ``shrink`` replaces a composite
    with one of its children; ``insert`` wraps a subtree in a new composite or decorator;
    ``threshold`` adds Gaussian noise whose scale is log-uniform in ``[sigma / 100, sigma]``
    times the feature's range width (coarse and fine moves in one operator);
    ``action`` changes an action (or ``learn``) into another. An operator that does not apply,
    breaks a limit or adds dead code (:func:`~evorl_deap.bt.generate.count_dead`) is
    redrawn, up to ``tries`` times; after that the tree is unchanged. New subtrees respect
    their slot (no action or ``learn`` as a non-last child of a composite).

    :param ind: the tree (a ``gp.PrimitiveTree`` individual).
    :param pset: the set made by :func:`~evorl_deap.bt.make_pset`.
    :param weights: relative weight per operator name; missing names weigh 0. Default
        ``threshold`` 2, the others 1.
    :param sigma: the largest threshold noise scale, as a fraction of the feature's range
        width (> 0).
    :param subtree_height: maximum height of a new subtree.
    :param max_height: the result's maximum height.
    :param max_size: the result's maximum number of nodes, or ``None``.
    :param tries: draws before giving up.
    :returns: ``(ind,)``.
    """
    _check_limits(max_height, max_size)
    _check_limit("subtree_height", subtree_height)
    if isinstance(tries, bool) or not isinstance(tries, int) or tries < 1:
        raise ValueError(f"tries must be an integer >= 1; got {tries!r}")
    if not (isinstance(sigma, (int, float)) and sigma > 0):
        raise ValueError(f"sigma must be a number > 0; got {sigma!r}")
    if weights is None:
        weights = _DEFAULT_WEIGHTS
    unknown = sorted(set(weights) - set(MUTATIONS))
    if unknown:
        raise ValueError(f"weights has unknown operators {unknown}; allowed: {list(MUTATIONS)}")
    w = [float(weights.get(op, 0.0)) for op in MUTATIONS]
    if any(x < 0 for x in w) or sum(w) <= 0:
        raise ValueError(f"weights must be >= 0 with a positive sum; got {dict(weights)}")
    mutator = _Mutator(ind, pset, sigma, subtree_height)
    dead = count_dead(ind)
    for _ in range(tries):
        op = random.choices(MUTATIONS, weights=w)[0]
        proposal = getattr(mutator, op)()
        if proposal is None:
            continue
        begin, end, new = proposal
        candidate = list(ind[:begin]) + new + list(ind[end:])
        if _fits(candidate, max_height, max_size) and count_dead(candidate) <= dead:
            ind[begin:end] = new
            break
    return (ind,)
