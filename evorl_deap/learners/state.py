"""Learned states as files and as inheritable values: average, perturb, save, load.

A learned state is a flat ``dict[str, numpy.ndarray]`` (see ``Learner.get_state``). Files are
``.npz`` archives read with ``allow_pickle=False``, so a shared file cannot run code and a
user can inspect it with ``numpy.load``. ``average_states`` and ``perturb_state`` dispatch to
the learner config, which knows which arrays are learnable.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["average_states", "load_state", "perturb_state", "save_state"]


def save_state(path: str | os.PathLike, state: Mapping[str, np.ndarray]) -> None:
    """Write ``state`` to ``path`` as an uncompressed ``.npz`` (numpy adds the suffix if absent).

    :raises TypeError: if a value is not a numeric array (object arrays would need pickle).
    """
    if not isinstance(state, Mapping):
        raise TypeError(f"state must be a mapping of arrays; got {type(state).__name__}")
    arrays = {}
    for key, value in state.items():
        if not isinstance(key, str):
            raise TypeError(f"state keys must be str; got {key!r}")
        arr = np.asarray(value)
        if arr.dtype.kind not in "biuf":
            raise TypeError(f"state[{key!r}] must be a numeric array; got dtype {arr.dtype}")
        arrays[key] = arr
    np.savez(path, **arrays)


def load_state(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read a state written by :func:`save_state` (no pickle is ever loaded)."""
    with np.load(path, allow_pickle=False) as data:
        return {key: data[key].copy() for key in data.files}


def average_states(
    config: Any, states: Sequence[Mapping[str, np.ndarray]], merge: str = "mean"
) -> dict[str, np.ndarray]:
    """``config.average(states, merge)``: the mate of the learned states."""
    return config.average(states, merge=merge)


def perturb_state(
    config: Any,
    state: Mapping[str, np.ndarray],
    rng: np.random.Generator,
    indpb: float,
    sigma: float | None = None,
) -> dict[str, np.ndarray]:
    """``config.perturb(state, rng, indpb, sigma)``: the learned-weight mutation."""
    return config.perturb(state, rng, indpb, sigma)
