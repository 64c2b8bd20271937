"""The files of a run folder: their names, and how each one is written and read back.

One folder per run holds plain files a person can read and a program can load without
unpickling code: ``config.json`` (the resolved configuration), ``logbook.csv`` and
``logbook.jsonl`` (one row per generation), ``best_tree.txt`` (the best instinct's canonical
text) with ``best_tree_render.txt`` (indented), ``best_tree.dot`` and ``best_tree.png`` (where
matplotlib is installed), ``best_learned.npz``
(its learned state, :func:`evorl_deap.save_state`), ``summary.json`` (written last: a folder
with a summary is a finished run) and ``checkpoint.pkl`` (for ``--resume`` only). The JSON
and logbook files are replaced atomically; every read checks what it reads and fails with one
:class:`FolderError` naming the file. Which files a run may remove is
:mod:`~evorl_deap.experiments.folder`'s concern.
"""

from __future__ import annotations

import csv
import gzip
import io
import json
import math
import os
import tempfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from evorl_deap.evolution.checkpoint import file_mode
from evorl_deap.experiments.spec import RunConfig

__all__ = [
    "CHECKPOINT",
    "CONFIG",
    "FolderError",
    "LEARNED",
    "LOGBOOK_CSV",
    "LOGBOOK_JSONL",
    "LOGBOOK_JSONL_GZ",
    "MANIFEST",
    "RUN_FILES",
    "SUMMARY",
    "SUMMARY_KEYS",
    "TREE",
    "TREE_DOT",
    "TREE_PNG",
    "TREE_RENDER",
    "find_runs",
    "flatten_logbook",
    "is_finished",
    "read_config",
    "read_logbook",
    "read_summary",
    "write_json",
    "write_logbook",
    "write_tree_picture",
]

CONFIG = "config.json"
SUMMARY = "summary.json"
LOGBOOK_CSV = "logbook.csv"
LOGBOOK_JSONL = "logbook.jsonl"
#: The gzip-packed logbook of a compact export (read where ``logbook.jsonl`` is absent).
LOGBOOK_JSONL_GZ = "logbook.jsonl.gz"
#: The most a packed logbook may unpack to (a 60,000-episode RL-only run is a few MB).
MAX_LOGBOOK_BYTES = 256 * 2**20
CHECKPOINT = "checkpoint.pkl"
TREE = "best_tree.txt"
TREE_RENDER = "best_tree_render.txt"
TREE_DOT = "best_tree.dot"
TREE_PNG = "best_tree.png"
LEARNED = "best_learned.npz"
MANIFEST = "manifest.json"
#: Files a run writes. ``--force`` removes those the manifest lists; in a folder written
#: before manifests existed, it removes these names only.
RUN_FILES = (CONFIG, SUMMARY, LOGBOOK_CSV, LOGBOOK_JSONL, CHECKPOINT, TREE, TREE_RENDER,
             TREE_DOT, TREE_PNG, LEARNED, MANIFEST)
#: ``summary.json`` keys that ``show`` and ``report`` read, with the types they need.
SUMMARY_KEYS: dict[str, tuple[type, ...]] = {
    "name": (str,), "solved": (bool,), "final_best": (int, float),
    "episodes": (int,), "generations": (int,),
}


class FolderError(ValueError):
    """A run folder cannot be used as asked (it holds another run, or is incomplete)."""


def _plain(value: Any) -> Any:
    """JSON-ready Python values from numpy scalars (NaN becomes ``None``)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_tree_picture(folder: str | os.PathLike, tree, pset) -> Path | None:
    """Write ``best_tree.png`` (drawn with matplotlib); ``None`` without matplotlib."""
    from evorl_deap.bt import render

    try:
        data = render(tree, pset, fmt="png")
    except ImportError:
        return None
    path = Path(folder) / TREE_PNG
    path.write_bytes(data)
    return path


def write_json(path: str | os.PathLike, data: Any) -> None:
    """Write ``data`` as indented JSON, atomically (a temporary file, then a rename)."""
    _atomic_write(Path(path), json.dumps(_plain(data), indent=2, sort_keys=True) + "\n")


def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        if hasattr(os, "fchmod"):  # mkstemp's 0600 would differ from the run's other files
            os.fchmod(fd, file_mode())
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def flatten_logbook(logbook) -> list[dict[str, Any]]:
    """One flat dict per record: the top-level columns, then ``<chapter>_<field>``."""
    rows = []
    for i, top in enumerate(logbook):
        row = {k: _plain(v) for k, v in top.items()}
        for name, chapter in sorted(logbook.chapters.items()):
            for key, value in chapter[i].items():
                if key not in top:
                    row[f"{name}_{key}"] = _plain(value)
        rows.append(row)
    return rows


def write_logbook(folder: str | os.PathLike, logbook) -> None:
    """Write ``logbook.csv`` and ``logbook.jsonl`` (both rewritten whole, atomically)."""
    folder = Path(folder)
    rows = flatten_logbook(logbook)
    fields: list[str] = []
    for row in rows:
        fields += [k for k in row if k not in fields]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    _atomic_write(folder / LOGBOOK_CSV, buf.getvalue())
    _atomic_write(folder / LOGBOOK_JSONL,
                  "".join(json.dumps(r, sort_keys=True) + "\n" for r in rows))


def _logbook_text(path: Path) -> str:
    """The text of ``logbook.jsonl`` or, where only that exists, of ``logbook.jsonl.gz`` (as
    compact exports keep it), read to at most :data:`MAX_LOGBOOK_BYTES`."""
    packed = path.with_name(LOGBOOK_JSONL_GZ)
    try:
        if path.exists():
            return path.read_text(encoding="utf-8")
        with gzip.open(packed, "rb") as f:
            data = f.read(MAX_LOGBOOK_BYTES + 1)
    except (OSError, UnicodeDecodeError, EOFError, zlib.error) as exc:
        raise FolderError(f"cannot read the logbook of {path.parent}: {exc}") from None
    if len(data) > MAX_LOGBOOK_BYTES:
        raise FolderError(f"{packed} unpacks to more than {MAX_LOGBOOK_BYTES} bytes; not a "
                          f"logbook this library wrote")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FolderError(f"cannot read {packed}: {exc}") from None


def read_logbook(folder: str | os.PathLike) -> list[dict[str, Any]]:
    """The rows of ``logbook.jsonl`` (or of its compact copy ``logbook.jsonl.gz``)."""
    path = Path(folder) / LOGBOOK_JSONL
    if not path.exists() and not path.with_name(LOGBOOK_JSONL_GZ).exists():
        return []
    lines = _logbook_text(path).splitlines()
    rows = []
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except ValueError as exc:
            raise FolderError(f"{path} line {n} is not valid JSON: {exc}") from None
        if not isinstance(row, dict) or not isinstance(row.get("episodes"), int):
            raise FolderError(f"{path} line {n} is not a logbook row (an object with an "
                              f"integer 'episodes')")
        rows.append(row)
    return rows


def read_config(folder: str | os.PathLike) -> RunConfig:
    """The :class:`RunConfig` of a run folder.

    :raises FolderError: if there is no readable ``config.json``.
    """
    path = Path(folder) / CONFIG
    try:
        data = json.loads(path.read_text())
        return RunConfig.from_dict(data["run"])
    except FileNotFoundError:
        raise FolderError(f"{folder} is not a run folder (no {CONFIG})") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise FolderError(f"{path} is not a readable run config: {exc}") from None


def read_summary(folder: str | os.PathLike) -> dict[str, Any]:
    """The ``summary.json`` of a finished run.

    :raises FolderError: if the run has not finished.
    """
    path = Path(folder) / SUMMARY
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FolderError(
            f"{folder} holds no finished run (no {SUMMARY}; resume it with --resume)"
        ) from None
    except (OSError, ValueError) as exc:
        raise FolderError(f"{path} is not readable: {exc}") from None
    if not isinstance(data, dict):
        raise FolderError(f"{path} is not a run summary (a JSON object)")
    for key, types in SUMMARY_KEYS.items():
        if key not in data:
            raise FolderError(f"{path} has no {key!r}; it is not a summary written by a run")
        value = data[key]
        if not isinstance(value, types) or (bool not in types and isinstance(value, bool)):
            raise FolderError(f"{path}: {key!r} is {value!r}; expected "
                              f"{' or '.join(t.__name__ for t in types)}")
    return data


def is_finished(folder: str | os.PathLike, config: RunConfig | None = None) -> bool:
    """True if ``folder`` holds a finished run (of ``config``, if given)."""
    folder = Path(folder)
    if not (folder / SUMMARY).exists() or not (folder / CONFIG).exists():
        return False
    try:
        return config is None or read_config(folder) == config
    except FolderError:
        return False


def find_runs(paths: list[str | os.PathLike]) -> list[Path]:
    """Run folders at or below ``paths`` (folders holding a ``config.json``), sorted.

    A report folder among ``paths`` (one holding a ``report.md``, as ``reproduce`` writes
    beside its runs, so ``runs/reproduce/*`` names it) is passed over.

    :raises FolderError: for a path that does not exist or holds no run folder, or if no
        path holds one.
    """
    found: set[Path] = set()
    for p in paths:
        p = Path(p)
        if not p.exists():
            raise FolderError(f"no such run folder: {p}")
        hits = [p] if (p / CONFIG).exists() else [c.parent for c in p.rglob(CONFIG)]
        hits = [h for h in hits if h.parent.name != "report"]
        if not hits and (p / "report.md").exists():
            continue
        if not hits:
            raise FolderError(f"{p} holds no run folder (no {CONFIG} at or below it)")
        found.update(hits)
    if not found:
        raise FolderError(f"no run folder in {', '.join(str(p) for p in paths)} (only reports)")
    return sorted(found)
