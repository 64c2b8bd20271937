"""Behaviour-tree node types registered in a DEAP ``PrimitiveSetTyped``.

:func:`make_pset` turns a gymnasium environment (or an observation/action space pair) into a
typed primitive set whose trees are behaviour trees: it registers rows of the node table
(:data:`~evorl_deap.bt.nodes.NODE_TYPES`), all returning the type :class:`Behaviour`;
conditions take a :class:`Feature` terminal and a ``float`` threshold. The set carries a
frozen :class:`BTSpec` as ``pset.bt_spec``: everything the generator, compiler, variation
and renderer need to know about the spaces.

Thresholds have no terminals in the set on purpose: a threshold must lie inside its own
feature's range, which DEAP's generators cannot know, so :func:`~evorl_deap.bt.gen_bt` draws
it after the feature. DEAP's own generators raise ``IndexError`` on this set; use ``gen_bt``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from deap import gp
from gymnasium import spaces

from evorl_deap.bt.nodes import NODE_TYPES, NODES, Action, Behaviour, Feature
from evorl_deap.envs.binning import default_ranges

__all__ = [
    "ALL_NODES",
    "ARITY",
    "BTSpec",
    "Behaviour",
    "DEFAULT_NODES",
    "Feature",
    "get_spec",
    "make_pset",
]


#: Every node type a pset can register, in table order (actions ``a<k>`` are always
#: registered).
ALL_NODES: tuple[str, ...] = tuple(t.name for t in NODE_TYPES)

#: The default node set: the table's rows marked ``default`` (two-child
#: ``sequence``/``selector``, ``invert``, both conditions and ``learn``). The others are
#: opt-in through ``nodes=``; the docs' node table says why.
DEFAULT_NODES: tuple[str, ...] = tuple(t.name for t in NODE_TYPES if t.default)

#: DEAP arguments per primitive node name (conditions count their feature and threshold).
ARITY: dict[str, int] = {t.name: len(t.args) for t in NODE_TYPES if t.args}


@dataclass(frozen=True)
class BTSpec:
    """What a behaviour-tree pset knows about its spaces (``pset.bt_spec``).

    :param n_features: number of observation features (a Box is flattened; Discrete has 1).
    :param n_actions: number of discrete environment actions (``a0`` ... ``a<n-1>``).
    :param feature_names: terminal name of each feature.
    :param ranges: ``(low, high)`` per feature; thresholds are drawn inside it.
    :param nodes: the node types registered, in :data:`ALL_NODES` order.
    :param default_action: the action taken when the tree is silent in EA-only mode.
    :param discrete_obs: ``True`` for a Discrete observation space (integer thresholds).
    :param obs_shape: shape of one observation from the space.
    """

    n_features: int
    n_actions: int
    feature_names: tuple[str, ...]
    ranges: tuple[tuple[float, float], ...]
    nodes: tuple[str, ...]
    default_action: int = 0
    discrete_obs: bool = False
    obs_shape: tuple[int, ...] = ()

    @property
    def action_names(self) -> tuple[str, ...]:
        """Terminal names of the actions."""
        return tuple(f"a{k}" for k in range(self.n_actions))


def get_spec(pset: Any) -> BTSpec:
    """The :class:`BTSpec` of a pset made by :func:`make_pset`, or ``ValueError``."""
    spec = getattr(pset, "bt_spec", None)
    if not isinstance(spec, BTSpec):
        raise ValueError(
            f"pset must be a primitive set made by evorl_deap.bt.make_pset (with a bt_spec "
            f"attribute); got {type(pset).__name__}"
        )
    return spec


def _spaces_of(env_or_spaces: Any) -> tuple[spaces.Space, spaces.Space, str | None]:
    if isinstance(env_or_spaces, (tuple, list)):
        if len(env_or_spaces) != 2 or not all(
            isinstance(s, spaces.Space) for s in env_or_spaces
        ):
            raise TypeError(
                "env_or_spaces must be a gymnasium Env or an (observation_space, "
                "action_space) pair of gymnasium spaces; got a sequence of "
                f"{[type(s).__name__ for s in env_or_spaces]}"
            )
        return env_or_spaces[0], env_or_spaces[1], None
    if isinstance(env_or_spaces, gym.Env) or (
        hasattr(env_or_spaces, "observation_space") and hasattr(env_or_spaces, "action_space")
    ):
        spec = getattr(env_or_spaces, "spec", None)
        env_id = getattr(spec, "id", None)
        return env_or_spaces.observation_space, env_or_spaces.action_space, env_id
    raise TypeError(
        "env_or_spaces must be a gymnasium Env or an (observation_space, action_space) pair; "
        f"got {type(env_or_spaces).__name__}"
    )


def _check_ranges(ranges: Any, n: int) -> list[tuple[float, float] | None]:
    if isinstance(ranges, np.ndarray):
        ranges = ranges.tolist()
    if not isinstance(ranges, Sequence) or isinstance(ranges, str) or len(ranges) != n:
        raise ValueError(
            f"ranges must be a sequence of {n} (low, high) pairs or None entries, one per "
            f"feature; got {ranges!r}"
        )
    out: list[tuple[float, float] | None] = []
    for d, r in enumerate(ranges):
        if r is None:
            out.append(None)
            continue
        try:
            lo, hi = (float(r[0]), float(r[1]))
        except (TypeError, ValueError, IndexError):
            raise ValueError(f"ranges[{d}] must be a (low, high) pair; got {r!r}") from None
        if len(r) != 2 or not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
            raise ValueError(
                f"ranges[{d}] must be a finite (low, high) pair with low < high; got {r!r}"
            )
        out.append((lo, hi))
    return out


def _feature_ranges(
    obs_space: spaces.Space, ranges: Any, env_id: str | None
) -> tuple[tuple[tuple[float, float], ...], bool, tuple[int, ...]]:
    if isinstance(obs_space, spaces.Discrete):
        lo, hi = float(obs_space.start), float(obs_space.start + obs_space.n - 1)
        if ranges is not None:
            given = _check_ranges(ranges, 1)[0]
            if given is not None:
                lo, hi = given
        return ((lo, hi),), True, ()
    if not isinstance(obs_space, spaces.Box):
        raise TypeError(
            f"observation_space must be a gymnasium Box or Discrete space; got "
            f"{type(obs_space).__name__}"
        )
    low = np.asarray(obs_space.low, dtype=np.float64).reshape(-1)
    high = np.asarray(obs_space.high, dtype=np.float64).reshape(-1)
    n = low.size
    given = _check_ranges(ranges, n) if ranges is not None else [None] * n
    fallback = default_ranges(env_id) if ranges is None else None
    if fallback is not None and len(fallback) != n:
        fallback = None
    out = []
    for d in range(n):
        if given[d] is not None:
            out.append(given[d])
        elif math.isfinite(low[d]) and math.isfinite(high[d]) and low[d] < high[d]:
            out.append((float(low[d]), float(high[d])))
        elif fallback is not None:
            out.append((float(fallback[d][0]), float(fallback[d][1])))
        else:
            raise ValueError(
                f"observation dimension {d} is unbounded ({low[d]}, {high[d]}) and has no "
                f"documented default range; pass ranges= with a finite (low, high) for it"
            )
    return tuple(out), False, tuple(int(s) for s in obs_space.shape)


def _check_nodes(nodes: Iterable[str] | None) -> tuple[str, ...]:
    if nodes is None:
        return DEFAULT_NODES
    if isinstance(nodes, str):
        raise TypeError(f"nodes must be a sequence of node names, not a string; got {nodes!r}")
    chosen = list(nodes)
    unknown = sorted(set(chosen) - set(ALL_NODES))
    if unknown:
        raise ValueError(f"nodes has unknown names {unknown}; allowed: {list(ALL_NODES)}")
    return tuple(n for n in ALL_NODES if n in chosen)


def _check_feature_names(names: Any, n: int, reserved: set[str]) -> tuple[str, ...]:
    if names is None:
        return tuple(f"x{d}" for d in range(n))
    names = tuple(names)
    if len(names) != n:
        raise ValueError(f"feature_names must have {n} names, one per feature; got {len(names)}")
    for name in names:
        if not isinstance(name, str) or not name.isidentifier():
            raise ValueError(f"feature_names must be Python identifiers; got {name!r}")
        if name in reserved:
            raise ValueError(
                f"feature_names must not reuse a node or action name; got {name!r}"
            )
    if len(set(names)) != n:
        raise ValueError(f"feature_names must be unique; got {names}")
    return names


def make_pset(
    env_or_spaces: Any,
    *,
    nodes: Iterable[str] | None = None,
    feature_names: Sequence[str] | None = None,
    ranges: Sequence[tuple[float, float] | None] | None = None,
    default_action: int = 0,
    env_id: str | None = None,
    name: str = "instinct",
) -> gp.PrimitiveSetTyped:
    """Build the typed primitive set of behaviour trees for an environment's spaces.

    :param env_or_spaces: a gymnasium env, or an ``(observation_space, action_space)`` pair.
        The observation space is a ``Box`` (any shape, flattened into features) or
        ``Discrete`` (one integer feature); the action space must be ``Discrete`` (start 0).
    :param nodes: node types to register, from :data:`ALL_NODES`; default
        :data:`DEFAULT_NODES`. Actions ``a0`` ... are always registered. Leave ``learn`` out
        for EA-only instincts.
    :param feature_names: terminal names of the features (identifiers); default ``x0``, ...
    :param ranges: ``(low, high)`` per feature, or ``None`` entries to use the space's
        bounds; unbounded dimensions without one use
        :func:`evorl_deap.envs.binning.default_ranges` of the env's id.
    :param default_action: the action taken where the tree is silent in EA-only mode.
    :param env_id: id used to look up default ranges when spaces are given as a pair.
    :param name: the pset's name.
    """
    obs_space, act_space, found_id = _spaces_of(env_or_spaces)
    if not isinstance(act_space, spaces.Discrete):
        raise TypeError(
            f"action_space must be a gymnasium Discrete space; got {type(act_space).__name__}"
        )
    if int(act_space.start) != 0:
        raise ValueError(
            f"action_space must be Discrete with start=0; got start={int(act_space.start)}"
        )
    n_actions = int(act_space.n)
    franges, discrete, shape = _feature_ranges(obs_space, ranges, env_id or found_id)
    chosen = _check_nodes(nodes)
    if isinstance(default_action, bool) or not isinstance(default_action, (int, np.integer)):
        raise TypeError(f"default_action must be an int; got {default_action!r}")
    if not 0 <= int(default_action) < n_actions:
        raise ValueError(
            f"default_action must be in [0, {n_actions}); got {default_action}"
        )
    action_names = [f"a{k}" for k in range(n_actions)]
    fnames = _check_feature_names(
        feature_names, len(franges), set(ALL_NODES) | set(action_names)
    )

    pset = gp.PrimitiveSetTyped(name, [], Behaviour)
    # Registered in table order, primitives before terminals, so that generation never
    # depends on set or dict ordering.
    types = [NODES[node] for node in chosen]
    for t in types:
        if t.args:
            pset.addPrimitive(t, list(t.args), Behaviour, name=t.name)
    for k, aname in enumerate(action_names):
        pset.addTerminal(Action(k), Behaviour, name=aname)
    for t in types:
        if not t.args:
            pset.addTerminal(t(), Behaviour, name=t.name)
    for d, fname in enumerate(fnames):
        pset.addTerminal(d, Feature, name=fname)
    pset.bt_spec = BTSpec(
        n_features=len(franges),
        n_actions=n_actions,
        feature_names=fnames,
        ranges=franges,
        nodes=chosen,
        default_action=int(default_action),
        discrete_obs=discrete,
        obs_shape=shape,
    )
    return pset
