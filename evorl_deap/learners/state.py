"""Learned states as files and as inheritable values: average, perturb, save, load.

A learned state is a flat ``dict[str, numpy.ndarray]`` (see ``Learner.get_state``). Files are
``.npz`` archives read with ``allow_pickle=False``, so a shared file cannot run code and a
user can inspect it with ``numpy.load``. :func:`load_state` trusts nothing in the file: it must
be a zip of ``.npy`` members whose headers declare numeric dtypes (checked, with the shapes
against an expected state when one is given, before any array is read), and every value must
be finite; each failure is one ``ValueError`` naming the file. ``average_states`` and
``perturb_state`` dispatch to the learner config, which knows which arrays are learnable; the
rules they and the stacks share (:func:`check_shapes`, :func:`average_arrays`,
:func:`merge_replays`) are here too.
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["MAX_STATE_BYTES", "average_arrays", "average_states", "check_shapes", "check_state",
           "load_state", "merge_replays", "perturb_state", "save_state"]

#: Largest learned-state file :func:`load_state` reads (uncompressed bytes).
MAX_STATE_BYTES = 1 << 30
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")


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


def _headers(path: Path) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """``{key: (shape, dtype)}`` from the ``.npy`` headers of an ``.npz``, no data read."""
    out = {}
    with zipfile.ZipFile(path) as zf:
        members = zf.infolist()
        total = sum(m.file_size for m in members)
        if total > MAX_STATE_BYTES:
            raise ValueError(f"it holds {total:,} bytes; at most {MAX_STATE_BYTES:,} are read")
        for member in members:
            if not member.filename.endswith(".npy"):
                raise ValueError(f"member {member.filename!r} is not an .npy array")
            with zf.open(member) as f:
                version = np.lib.format.read_magic(f)
                if version == (1, 0):
                    shape, _, dtype = np.lib.format.read_array_header_1_0(f)
                elif version == (2, 0):
                    shape, _, dtype = np.lib.format.read_array_header_2_0(f)
                else:
                    raise ValueError(f"member {member.filename!r} has .npy format {version}")
            out[member.filename[:-4]] = (tuple(shape), np.dtype(dtype))
    return out


def check_state(state: Mapping[str, np.ndarray], like: Mapping[str, np.ndarray] | None = None,
                where: str = "state") -> None:
    """Raise ``ValueError`` (naming ``where``) unless every value of ``state`` is a finite
    numeric array and, given ``like``, ``state`` has its keys, shapes and kinds of dtype."""
    for key, value in state.items():
        arr = np.asarray(value)
        if arr.dtype.kind not in "biuf":
            raise ValueError(f"{where}: {key!r} has dtype {arr.dtype}; numbers are expected")
        if arr.dtype.kind == "f" and not np.isfinite(arr).all():
            raise ValueError(f"{where}: {key!r} holds {int((~np.isfinite(arr)).sum())} "
                             f"non-finite value(s) (NaN or infinity)")
    if like is not None:
        _fits({k: (np.shape(v), np.asarray(v).dtype) for k, v in state.items()}, like, where)


def load_state(path: str | os.PathLike,
               like: Mapping[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Read a state written by :func:`save_state` (no pickle is ever loaded).

    :param like: an expected state (e.g. ``learner.get_state()``): the file must have its
        keys, shapes and kinds of dtype, checked from the array headers before any data is read.
    :raises ValueError: naming the file, if it is missing, a folder, not an ``.npz`` archive,
        damaged, holds non-numeric or non-finite values, or does not fit ``like``.
    """
    path = Path(path)
    where = f"learned-state file {path}"
    if path.is_dir():
        raise ValueError(f"{where} is a folder, not an .npz archive")
    try:
        with open(path, "rb") as f:
            head = f.read(4)
    except OSError as exc:
        raise ValueError(f"cannot read {where}: {exc.strerror or exc}") from None
    if head not in _ZIP_MAGIC:
        raise ValueError(f"{where} is not an .npz archive (empty, truncated or another format)")
    try:
        headers = _headers(path)
        for key, (_, dtype) in headers.items():
            if dtype.kind not in "biuf":
                raise ValueError(f"{key!r} has dtype {dtype}; numbers are expected")
        if like is not None:
            _fits(headers, like, where)
        with np.load(path, allow_pickle=False) as data:
            state = {key: data[key].copy() for key in data.files}
    except ValueError as exc:
        text = str(exc)
        raise ValueError(text if text.startswith(where) else f"{where}: {text}") from None
    except (zipfile.BadZipFile, EOFError, OSError, KeyError) as exc:
        raise ValueError(f"{where} is damaged ({type(exc).__name__}: {exc})") from None
    check_state(state, like, where)
    return state


#: Keys under this prefix hold one row per stored transition (an inherited replay buffer):
#: their first dimension is the number of rows and may differ from the reference state's.
ROWS_PREFIX = "replay."


def _fits(headers: dict, like: Mapping[str, np.ndarray], where: str) -> None:
    """``headers`` (``{key: (shape, dtype)}``) has the keys, shapes and dtype kinds of
    ``like`` (row arrays, :data:`ROWS_PREFIX`, any number of rows)."""
    if set(headers) != set(like):
        missing, extra = sorted(set(like) - set(headers)), sorted(set(headers) - set(like))
        raise ValueError(f"{where} does not fit this learner: missing keys {missing}, "
                         f"unexpected keys {extra}")
    for key, ref in like.items():
        want = np.asarray(ref)
        shape, dtype = headers[key]
        rows = key.startswith(ROWS_PREFIX) and len(shape) == want.ndim >= 1
        if (shape[1:] != want.shape[1:]) if rows else (shape != want.shape):
            raise ValueError(f"{where}: {key!r} has shape {shape}; this learner needs "
                             f"{want.shape}")
        if not np.can_cast(dtype, want.dtype, "same_kind"):
            raise ValueError(f"{where}: {key!r} has dtype {dtype}; this learner needs "
                             f"{want.dtype}")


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


def check_shapes(
    state: Mapping[str, np.ndarray],
    expected: Mapping[str, tuple[int, ...]],
    optional: Mapping[str, Mapping[str, tuple[int, ...]]] | None = None,
) -> dict[str, np.ndarray]:
    """Check that ``state`` has exactly the keys and shapes of ``expected``, and of each of
    the ``optional`` groups of keys (``{group: {key: shape}}``) that is present (a group is
    wholly present or wholly absent).

    :returns: a dict of arrays (copies; ``age``, ``q`` and ``visits`` as float64) of the
        checked keys, ``expected``'s first.
    :raises ValueError: naming the missing/unexpected keys, a partly present group, or the key
        and both shapes.
    """
    if not isinstance(state, Mapping):
        raise TypeError(f"state must be a mapping of arrays; got {type(state).__name__}")
    want, allowed = dict(expected), set()
    for group, keys in (optional or {}).items():
        present = [k for k in keys if k in state]
        if present and len(present) != len(keys):
            missing = [k for k in keys if k not in state]
            raise ValueError(f"state keys do not match: the {group} arrays are partly present, "
                             f"missing {missing}")
        if present:
            want.update(keys)
        allowed.update(keys)
    missing = [k for k in want if k not in state]
    extra = [k for k in state if k not in want and k not in allowed]
    if missing or extra:
        raise ValueError(f"state keys do not match: missing {missing}, unexpected {extra}")
    out = {}
    for key, shape in want.items():
        arr = np.asarray(state[key])
        if arr.shape != tuple(shape):
            raise ValueError(
                f"state[{key!r}] has shape {arr.shape}; this learner expects {tuple(shape)}"
            )
        out[key] = np.array(arr, dtype=np.float64 if key in ("age", "q", "visits") else None)
    return out


def average_arrays(states: Sequence[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Element-wise mean of every array over ``states`` (the paper's mate).

    :raises ValueError: for an empty sequence or states with different keys/shapes.
    """
    if isinstance(states, Mapping) or len(states) == 0:
        raise ValueError("states must be a non-empty sequence of state dicts")
    first = states[0]
    for i, s in enumerate(states[1:], start=1):
        if set(s) != set(first):
            raise ValueError(
                f"states[{i}] has keys {sorted(s)}; states[0] has {sorted(first)}"
            )
        for k in first:
            if np.shape(s[k]) != np.shape(first[k]):
                raise ValueError(
                    f"states[{i}][{k!r}] has shape {np.shape(s[k])}; states[0] has "
                    f"{np.shape(first[k])}"
                )
    out = {}
    for k in first:
        ref = np.asarray(first[k])
        dtype = ref.dtype if np.issubdtype(ref.dtype, np.floating) else np.float64
        out[k] = np.mean([np.asarray(s[k], dtype=np.float64) for s in states], axis=0).astype(
            dtype
        )
    return out


def merge_replays(states: Sequence[Mapping[str, np.ndarray]], bound: int
                  ) -> dict[str, np.ndarray]:
    """The parents' ``replay.*`` arrays (one row per transition, oldest first) merged: their
    newest transitions taken in turn (the newest of ``states[0]``, the newest of ``states[1]``,
    the next newest of ``states[0]``, ...) up to ``bound``, in chronological order.

    :raises ValueError: if the states' replay keys differ.
    """
    keys = sorted(k for k in states[0] if k.startswith("replay."))
    for i, s in enumerate(states):
        if sorted(k for k in s if k.startswith("replay.")) != keys:
            raise ValueError(f"states[{i}] has other replay keys than states[0] ({keys})")
    if not keys:
        return {}
    sizes = [len(s[keys[0]]) for s in states]
    rank = np.concatenate([np.arange(n)[::-1] for n in sizes])  # 0: a parent's newest
    parent = np.concatenate([np.full(n, j) for j, n in enumerate(sizes)])
    order = np.lexsort((parent, rank))[:max(int(bound), 0)]
    order = order[np.lexsort((parent[order], -rank[order]))]
    return {k: np.concatenate([np.asarray(s[k]) for s in states])[order] for k in keys}
