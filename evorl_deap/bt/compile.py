"""Compile a behaviour tree into an :class:`Instinct` with a scalar and a batched face.

The idea: a tick's decision is its first claim, and before a claim every status is SUCCESS
or FAILURE (only actions and ``learn`` run). So the scalar face is generated Python source
in which a condition is a comparison, ``sequence``/``selector`` are ``if`` blocks and an
action is a ``return``: no per-node calls. Nesting is bounded (deep subtrees move into helper
functions), so trees far deeper than ``gp.compile``'s ~200-level limit compile. The source is
regenerated on unpickle from a flat program, never pickled as code.

The batched face evaluates every distinct condition on all observations in one numpy
comparison, packs the outcome bits of each row into an integer and looks the decision up in
a table computed once (lazily) from the tree; trees with too many distinct conditions for a
table fall back to a masked interpreter over the same bits. Both faces are tested against the
reference semantics of :mod:`evorl_deap.bt.nodes`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from deap import gp

from evorl_deap.bt.nodes import COMPOSITES, CONDITIONS, DECORATORS
from evorl_deap.bt.parse import parse_bt
from evorl_deap.bt.pset import ARITY, BTSpec, get_spec

__all__ = ["DecisionTable", "Instinct", "compile_bt", "decode_tree"]

_LEARN = -1  # generated code's return value for a `learn` claim
_FAIL = -2  # ... for no claim, status FAILURE
_SUCC = -3  # ... for no claim, status SUCCESS
_MAX_DEPTH_PER_FUNCTION = 24
_MAX_EXPR_HEIGHT = 12
_MAX_TABLE_BITS = 16
_MAX_BATCH_HEIGHT = 300


def _tree_error(pos: int, node: Any, why: str) -> ValueError:
    name = getattr(node, "name", repr(node))
    return ValueError(
        f"tree does not fit this pset: node {name!r} at position {pos} {why} (was the tree "
        f"built on another pset?)"
    )


def decode_tree(tree: Any, pset: gp.PrimitiveSetTyped) -> tuple[tuple, ...]:
    """Check ``tree`` against ``pset`` and return its flat program.

    The program is the prefix list as plain tuples: ``("le"|"gt", feature, threshold)``,
    ``("a", k)``, ``("learn",)``, or ``(composite_name,)``.

    :param tree: a ``gp.PrimitiveTree`` (or prefix list), or its text.
    :raises ValueError: if a node is not in the pset, has the wrong type, or the tree is
        incomplete.
    """
    spec = get_spec(pset)
    if isinstance(tree, str):
        tree = parse_bt(tree, pset)
    if not isinstance(tree, (list, tuple)) or len(tree) == 0:
        raise ValueError(f"tree must be a non-empty gp.PrimitiveTree; got {tree!r}")
    actions = {a: k for k, a in enumerate(spec.action_names)}
    features = {f: d for d, f in enumerate(spec.feature_names)}
    structural = set(spec.nodes) & set(COMPOSITES + DECORATORS)
    conditions = set(spec.nodes) & set(CONDITIONS)
    program: list[tuple] = []
    pending = 1
    i, n = 0, len(tree)
    while i < n:
        if pending == 0:
            raise _tree_error(i, tree[i], "follows a complete tree")
        node = tree[i]
        name = getattr(node, "name", None)
        arity = getattr(node, "arity", None)
        pending -= 1
        if name in structural and arity == ARITY[name]:
            program.append((name,))
            pending += arity
            i += 1
        elif name in conditions and arity == 2:
            if i + 2 >= n:
                raise _tree_error(i, node, "lacks its feature and threshold")
            fnode, tnode = tree[i + 1], tree[i + 2]
            fname = getattr(fnode, "name", None)
            if fname not in features or getattr(fnode, "arity", 1) != 0:
                raise _tree_error(i + 1, fnode, f"is not a feature ({list(spec.feature_names)})")
            value = getattr(tnode, "value", None)
            if (
                getattr(tnode, "arity", 1) != 0
                or isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
            ):
                raise _tree_error(i + 2, tnode, "is not a finite threshold")
            program.append((name, features[fname], float(value)))
            i += 3
        elif name in actions and arity == 0:
            program.append(("a", actions[name]))
            i += 1
        elif name == "learn" and "learn" in spec.nodes and arity == 0:
            program.append(("learn",))
            i += 1
        else:
            raise _tree_error(i, node, f"is not a behaviour node of this pset {spec.nodes}")
    if pending:
        raise ValueError(f"tree is incomplete: {pending} child slot(s) left unfilled")
    return tuple(program)


class _N:
    """A parsed node: kind, children, payload, height, and whether it can claim."""

    __slots__ = ("kind", "kids", "feature", "threshold", "action", "height", "pure")

    def __init__(self, kind: str, kids: tuple = (), feature: int = -1, threshold: float = 0.0,
                 action: int = -1) -> None:
        self.kind = kind
        self.kids = kids
        self.feature = feature
        self.threshold = threshold
        self.action = action
        self.height = 1 + max((k.height for k in kids), default=-1)
        self.pure = kind in CONDITIONS or (bool(kids) and all(k.pure for k in kids))


def _parse(program: tuple[tuple, ...]) -> _N:
    stack: list[_N] = []
    for op in reversed(program):
        kind = op[0]
        if kind in CONDITIONS:
            stack.append(_N(kind, feature=op[1], threshold=op[2]))
        elif kind == "a":
            stack.append(_N("a", action=op[1]))
        elif kind == "learn":
            stack.append(_N("learn"))
        else:
            k = ARITY[kind]
            kids = tuple(stack[-1:-k - 1:-1])
            del stack[-k:]
            stack.append(_N(kind, kids))
    return stack[0]


class _CodeGen:
    """Generates the scalar tick's source; see the module docstring."""

    def __init__(self, n_features: int) -> None:
        self.args = ", ".join(f"v{d}" for d in range(n_features))
        self.functions: list[list[str]] = []
        self.queue: list[tuple[int, _N]] = []
        self.temp = 0

    def expr(self, node: _N) -> str:
        kind = node.kind
        if kind == "le":
            return f"v{node.feature} <= {node.threshold!r}"
        if kind == "gt":
            return f"v{node.feature} > {node.threshold!r}"
        parts = [self.expr(k) for k in node.kids]
        # Without a claim below, children's statuses are pure functions of the observation,
        # so ticking all (parallel) or ticking n times (repeat) equals short-circuit logic.
        if kind in ("sequence", "sequence3", "parallel_all"):
            return "(" + " and ".join(parts) + ")"
        if kind in ("selector", "selector3", "parallel_one"):
            return "(" + " or ".join(parts) + ")"
        if kind == "repeat":
            return parts[0]
        return f"(not {parts[0]})"  # invert, until_fail

    def function(self, root: _N) -> int:
        fid = len(self.functions)
        self.functions.append([])
        self.queue.append((fid, root))
        return fid

    def build(self, root: _N) -> str:
        self.function(root)
        while self.queue:
            fid, node = self.queue.pop(0)
            lines = [f"def _f{fid}({self.args}):"]
            need = fid != 0
            lines += self.stmt(node, 1, 0, need)
            lines.append("    return -3 if s else -2" if need else "    return -2")
            self.functions[fid] = lines
        return "\n".join(line for fn in self.functions for line in fn) + "\n"

    def stmt(self, node: _N, ind: int, depth: int, need: bool) -> list[str]:
        """Lines ticking ``node``; if ``need``, they leave its status in ``s``."""
        pad = "    " * ind
        if node.pure and node.height <= _MAX_EXPR_HEIGHT:
            return [f"{pad}s = {self.expr(node)}"] if need else []
        kind = node.kind
        if kind == "a":
            return [f"{pad}return {node.action}"]
        if kind == "learn":
            return [f"{pad}return {_LEARN}"]
        if depth >= _MAX_DEPTH_PER_FUNCTION:
            fid = self.function(node)
            lines = [f"{pad}r = _f{fid}({self.args})", f"{pad}if r > {_FAIL}:",
                     f"{pad}    return r"]
            if need:
                lines.append(f"{pad}s = r == {_SUCC}")
            return lines
        if kind in ("sequence", "sequence3", "selector", "selector3"):
            return self.chain(node.kids, kind.startswith("sequence"), ind, depth, need)
        if kind in ("parallel_all", "parallel_one"):
            temp = f"t{self.temp}"
            self.temp += 1
            join = "and" if kind == "parallel_all" else "or"
            lines = self.stmt(node.kids[0], ind, depth + 1, True)
            lines.append(f"{pad}{temp} = s")
            lines += self.stmt(node.kids[1], ind, depth + 1, True)
            if need:
                lines.append(f"{pad}s = {temp} {join} s")
            return lines
        lines = self.stmt(node.kids[0], ind, depth + 1, need)
        if need and kind in ("invert", "until_fail"):
            lines.append(f"{pad}s = not s")
        return lines

    def chain(self, kids: tuple, is_seq: bool, ind: int, depth: int, need: bool) -> list[str]:
        pad = "    " * ind
        first, rest = kids[0], kids[1:]
        if not rest:
            return self.stmt(first, ind, depth + 1, need)
        inner = self.chain(rest, is_seq, ind + 1, depth + 1, need)
        if not inner:
            inner = [f"{pad}    pass"]
        if first.pure and first.height <= _MAX_EXPR_HEIGHT:
            test = self.expr(first)
            if need:
                return [f"{pad}s = {test}", f"{pad}if {'s' if is_seq else 'not s'}:"] + inner
            return [f"{pad}if {test if is_seq else f'not ({test})'}:"] + inner
        lines = self.stmt(first, ind, depth + 1, True)
        return lines + [f"{pad}if {'s' if is_seq else 'not s'}:"] + inner


def _conditions(root: _N) -> list[tuple[str, int, float]]:
    found: dict[tuple[str, int, float], None] = {}
    stack = [root]
    while stack:
        node = stack.pop()
        if node.kind in CONDITIONS:
            found.setdefault((node.kind, node.feature, node.threshold), None)
        stack.extend(reversed(node.kids))
    return list(found)


def _f32_bounds(conds: list[tuple[str, int, float]], width: int) -> np.ndarray:
    """Bounds ``b`` with ``sign * x < b`` exactly equal to each condition for float32 ``x``.

    For float32 ``y`` and real ``s``: ``y < s`` iff ``y < c``, ``c`` the least float32 >= s;
    and ``x <= t`` iff ``x < c``, ``c`` the least float32 > t.
    """
    out = np.full(width, -np.inf, dtype=np.float32)
    inf32 = np.float32(np.inf)
    with np.errstate(over="ignore"):
        for j, (kind, _, t) in enumerate(conds):
            s = t if kind == "le" else -t
            c = np.float32(s)
            if float(c) < s or (kind == "le" and float(c) == s):
                c = np.nextafter(c, inf32)
            out[j] = c
    return out


class _MaskRun:
    """Batched reference tick over a boolean matrix of condition outcomes."""

    def __init__(self, bits: np.ndarray, index: dict, loop_limit: int) -> None:
        self.bits = bits
        self.index = index
        self.limit = loop_limit
        self.free = np.ones(bits.shape[0], dtype=bool)
        self.out = np.full(bits.shape[0], -1, dtype=np.int64)

    def run(self, node: _N, act: np.ndarray) -> np.ndarray:
        """Tick ``node`` on rows ``act`` (all unclaimed); returns rows that ended SUCCESS."""
        kind = node.kind
        if kind in CONDITIONS:
            return act & self.bits[:, self.index[(kind, node.feature, node.threshold)]]
        if kind in ("a", "learn"):
            if kind == "a":
                self.out[act] = node.action
            self.free &= ~act
            return np.zeros_like(act)
        if kind in ("sequence", "sequence3"):
            for kid in node.kids:
                act = self.run(kid, act)
            return act
        if kind in ("selector", "selector3"):
            succ = np.zeros_like(act)
            for kid in node.kids:
                s = self.run(kid, act)
                succ |= s
                act = act & self.free & ~s
            return succ
        if kind in ("parallel_all", "parallel_one"):
            hits = np.zeros_like(act)
            for kid in node.kids:
                live = act & self.free
                s = self.run(kid, live)
                hits |= (live & self.free & ~s) if kind == "parallel_all" else s
            if kind == "parallel_all":
                return act & self.free & ~hits
            return act & self.free & hits
        if kind == "invert":
            s = self.run(node.kids[0], act)
            return act & self.free & ~s
        if kind == "repeat":
            for _ in range(self.limit):
                act = self.run(node.kids[0], act)
            return act
        succ = np.zeros_like(act)  # until_fail
        for _ in range(self.limit):
            s = self.run(node.kids[0], act)
            succ |= act & self.free & ~s
            act = s
        return succ


@dataclass(frozen=True, eq=False)
class DecisionTable:
    """An instinct's batched face as data, for code that ticks many instincts at once.

    For an observation ``x`` (a flat row of ``n_features`` values of dtype ``t``), bit ``j``
    is ``signs[t][j] * x[features[j]] < bounds[t][j]`` (each ``le`` / ``gt`` condition as one
    strict comparison, exact in both float32 and float64), and the decision is
    ``table[sum(bit_j << j)]``: an action, or ``-1`` where the learner decides.
    """

    #: Feature index of each condition, shape ``(m,)``.
    features: np.ndarray
    #: ``{np.float32: (m,), np.float64: (m,)}`` signs (``+1`` for ``le``, ``-1`` for ``gt``).
    signs: dict
    #: ``{np.float32: (m,), np.float64: (m,)}`` strict upper bounds of the signed values.
    bounds: dict
    #: Decision per bit pattern, shape ``(2**m,)``, int64.
    table: np.ndarray

    @property
    def n_conditions(self) -> int:
        return len(self.features)

    @property
    def claims_everything(self) -> bool:
        """True if every bit pattern gives an action: the learner is never asked."""
        return bool((self.table >= 0).all())


class Instinct:
    """A compiled behaviour tree: ``instinct(obs) -> int | None`` and ``instinct.batch``.

    ``None`` means the tree is silent or ``learn`` claimed the step: the learner decides (in
    EA-only mode, take ``spec.default_action``). Picklable; the generated code is rebuilt
    when unpickled.

    :ivar spec: the pset's :class:`~evorl_deap.bt.pset.BTSpec`.
    :ivar program: the flat program (see :func:`decode_tree`).
    """

    def __init__(self, program: tuple[tuple, ...], spec: BTSpec) -> None:
        self.program = program
        self.spec = spec
        self._build()

    def _build(self) -> None:
        self._root = _parse(self.program)
        self.source = _CodeGen(self.spec.n_features).build(self._root)
        namespace: dict[str, Any] = {"__builtins__": {}}
        exec(compile(self.source, "<instinct>", "exec"), namespace)  # noqa: S102
        self._fn = namespace["_f0"]
        conds = _conditions(self._root)
        self._index = {c: j for j, c in enumerate(conds)}
        m = len(conds)
        # Columns padded to whole bytes so one flat packbits turns a row's bits into its
        # table index. x <= t  <=>  x < nextafter(t, inf), and x > t  <=>  -x < -t: a single
        # strict comparison for both kinds, exact in float64 and False for NaN as in the
        # scalar face. A pad column compares 0 < -inf: always False.
        width = 8 if m <= 8 else 16
        self._width = width if m <= _MAX_TABLE_BITS else m
        feat = np.zeros(self._width, dtype=np.intp)
        sign = np.ones(self._width, dtype=np.float64)
        bound = np.full(self._width, -np.inf, dtype=np.float64)
        for j, (kind, f, t) in enumerate(conds):
            feat[j] = f
            sign[j] = 1.0 if kind == "le" else -1.0
            bound[j] = np.nextafter(t, np.inf) if kind == "le" else -t
        self._feat = feat
        # Same-dtype operands avoid numpy's slow mixed-type loops: float32 observations get
        # float32 bounds, exact by _f32_bounds.
        self._signs = {np.float64: sign, np.float32: sign.astype(np.float32)}
        self._bounds = {np.float64: bound, np.float32: _f32_bounds(conds, self._width)}
        self._table: np.ndarray | None = None
        self._tiles: dict = {}

    def __getstate__(self) -> dict:
        return {"program": self.program, "spec": self.spec}

    def __setstate__(self, state: dict) -> None:
        self.program = state["program"]
        self.spec = state["spec"]
        self._build()

    def __repr__(self) -> str:
        return f"Instinct({len(self.program)} nodes, {self.spec.n_features} features)"

    @property
    def n_conditions(self) -> int:
        """Number of distinct conditions (the batched face's bits)."""
        return len(self._index)

    def decision_table(self) -> DecisionTable | None:
        """The batched face as a :class:`DecisionTable` (computed once, then cached), or
        ``None`` for a tree too large to tabulate (more than 16 distinct conditions, or deeper
        than 300 levels), which :meth:`batch` ticks another way."""
        m = len(self._index)
        if m > _MAX_TABLE_BITS or self._root.height > _MAX_BATCH_HEIGHT:
            return None
        return DecisionTable(
            features=self._feat[:m].copy(),
            signs={t: v[:m].copy() for t, v in self._signs.items()},
            bounds={t: v[:m].copy() for t, v in self._bounds.items()},
            table=self._lookup(),
        )

    def _values(self, obs: Any) -> list:
        arr = np.asarray(obs)
        if arr.dtype == object or arr.dtype.kind not in "biuf":
            raise ValueError(f"obs must hold numbers; got dtype {arr.dtype}")
        if arr.size != self.spec.n_features or (arr.ndim > 1 and arr.shape != self.spec.obs_shape):
            raise ValueError(
                f"obs must have {self.spec.n_features} values (shape "
                f"{self.spec.obs_shape or (1,)}); got shape {arr.shape}"
            )
        return arr.reshape(-1).tolist()

    def __call__(self, obs: Any) -> int | None:
        """The decision for one observation: an action index, or ``None`` (learner decides).

        :param obs: a 1-D array (any float dtype), list or tuple of ``n_features`` numbers
            (an integer for a Discrete observation space).
        """
        try:
            r = self._fn(*obs.tolist())
        except (AttributeError, TypeError):
            r = self._fn(*self._values(obs))
        return r if r >= 0 else None

    def _obs2d(self, obs: Any) -> np.ndarray:
        arr = np.asarray(obs)
        n = self.spec.n_features
        if arr.dtype.kind not in "biuf":
            raise ValueError(f"obs must hold numbers; got dtype {arr.dtype}")
        if self.spec.discrete_obs and arr.ndim == 1:
            arr = arr.reshape(-1, 1)
        elif arr.ndim > 2 and arr.shape[1:] == self.spec.obs_shape:
            arr = arr.reshape(arr.shape[0], -1)
        if arr.ndim != 2 or arr.shape[1] != n:
            raise ValueError(f"obs must have shape (n, {n}); got shape {arr.shape}")
        if arr.dtype != np.float32 and arr.dtype != np.float64:
            arr = arr.astype(np.float64)
        return arr

    def _decide_bits(self, bits: np.ndarray) -> np.ndarray:
        run = _MaskRun(bits, self._index, self.spec.loop_limit)
        run.run(self._root, np.ones(bits.shape[0], dtype=bool))
        return run.out

    def _lookup(self) -> np.ndarray:
        if self._table is None:
            m = len(self._index)
            codes = np.arange(1 << m, dtype=np.int64)
            bits = ((codes[:, None] >> np.arange(m)) & 1).astype(bool)
            self._table = self._decide_bits(bits)
        return self._table

    def _tiled(self, n: int, dtype: type) -> tuple[np.ndarray, np.ndarray]:
        """Signs and bounds repeated for ``n`` rows of ``dtype`` (cached for the last ``n``)."""
        key = (n, dtype)
        tiles = self._tiles.get(key)
        if tiles is None:
            if len(self._tiles) > 4:
                self._tiles.clear()
            tiles = self._tiles[key] = (np.tile(self._signs[dtype], (n, 1)),
                                        np.tile(self._bounds[dtype], (n, 1)))
        return tiles

    def batch(self, obs: Any) -> tuple[np.ndarray, np.ndarray]:
        """Decisions for many observations at once, equal to the scalar face row by row.

        :param obs: shape ``(n, n_features)`` (or ``(n,)`` for a Discrete space).
        :returns: ``(actions, claimed)``: int64 actions, ``-1`` where not claimed, and a bool
            mask of the rows where the instinct chose an environment action.
        """
        arr = self._obs2d(obs)
        if self._root.height > _MAX_BATCH_HEIGHT:
            actions = np.array([-1 if (a := self(row)) is None else a for row in arr],
                               dtype=np.int64).reshape(-1)
            return actions, actions >= 0
        if not self._index:
            actions = np.full(arr.shape[0], self._lookup()[0], dtype=np.int64)
            return actions, actions >= 0
        sign, bound = self._tiled(arr.shape[0], arr.dtype.type)
        values = arr.take(self._feat, axis=1)
        values *= sign
        bits = values < bound
        if len(self._index) <= _MAX_TABLE_BITS:  # pad columns are 0 bits: index < 2**m
            codes = np.packbits(bits.reshape(-1), bitorder="little")
            if self._width == 16:
                codes = codes.view("<u2")
            actions = self._lookup()[codes]
        else:
            actions = self._decide_bits(bits)
        return actions, actions >= 0


def compile_bt(tree: Any, pset: gp.PrimitiveSetTyped) -> Instinct:
    """Compile a behaviour tree of ``pset`` into an :class:`Instinct`.

    :param tree: a ``gp.PrimitiveTree`` built on ``pset`` (or its prefix list, or its text).
    :param pset: the set made by :func:`~evorl_deap.bt.make_pset`.
    :raises ValueError: if the tree does not fit ``pset``.
    """
    return Instinct(decode_tree(tree, pset), get_spec(pset))
