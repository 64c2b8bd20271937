"""Compile a behaviour tree into an :class:`Instinct` with a scalar and a batched face.

The idea: a tick's decision is its first claim, and before a claim every status is SUCCESS
or FAILURE (only actions and ``learn`` run). The scalar face
(:mod:`~evorl_deap.bt.codegen`) is generated Python source in which conditions are
comparisons and claims are ``return`` statements; the batched face
(:mod:`~evorl_deap.bt.bits`) evaluates every distinct condition on all observations in one
numpy comparison and looks each row's decision up in a table computed once (lazily) from
the tree. Both follow the node table's rules (:mod:`~evorl_deap.bt.nodes`) and are tested
against its reference semantics. The generated source is rebuilt on unpickle from a flat
program, never pickled as code.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from deap import gp

from evorl_deap.bt.bits import DecisionTable, MaskRun, comparisons, conditions_of, f32_bounds
from evorl_deap.bt.codegen import parse_program, scalar_source
from evorl_deap.bt.nodes import COMPOSITES, CONDITIONS, DECORATORS
from evorl_deap.bt.parse import parse_bt
from evorl_deap.bt.pset import ARITY, BTSpec, get_spec

__all__ = ["DecisionTable", "Instinct", "compile_bt", "decode_tree"]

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
        self._root = parse_program(self.program)
        self.source = scalar_source(self._root, self.spec.n_features)
        namespace: dict[str, Any] = {"__builtins__": {}}
        exec(compile(self.source, "<instinct>", "exec"), namespace)  # noqa: S102
        self._fn = namespace["_f0"]
        conds = conditions_of(self._root)
        self._index = {c: j for j, c in enumerate(conds)}
        m = len(conds)
        # Columns padded to whole bytes so one flat packbits turns a row's bits into its
        # table index; a pad column is always False.
        width = 8 if m <= 8 else 16
        self._width = width if m <= _MAX_TABLE_BITS else m
        feat, sign, bound = comparisons(conds, self._width)
        self._feat = feat
        # Same-dtype operands avoid numpy's slow mixed-type loops: float32 observations get
        # float32 bounds, exact by f32_bounds.
        self._signs = {np.float64: sign, np.float32: sign.astype(np.float32)}
        self._bounds = {np.float64: bound, np.float32: f32_bounds(conds, self._width)}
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
    def scalar_tick(self) -> Callable[..., int]:
        """The scalar face as a plain function of the features' values, for loops that
        already hold them as Python numbers: ``scalar_tick(*values)`` is an action ``>= 0``,
        or a negative number where the learner decides. :meth:`__call__` checks and
        converts an observation, then calls it."""
        return self._fn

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
        run = MaskRun(bits, self._index)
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
