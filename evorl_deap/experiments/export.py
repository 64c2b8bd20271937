"""Finished runs copied as compact results: what a repository keeps of a long grid.

A run folder holds a checkpoint (megabytes: the population with its learned states) and the
best agent's learned state (a Q-table or network weights). Neither is needed to read the run
back: its configuration, summary, logbook and best tree are enough for every table and figure
of :func:`~evorl_deap.experiments.write_report` (the coverage map shows where the tree
claims; it needs no learned state). :func:`export_runs` copies exactly those files of every
finished run, so a grid that runs over several sittings can commit each finished cell as it
goes, and ``evorl-deap report`` regenerates the pages from the copies.
"""

from __future__ import annotations

import filecmp
import gzip
import shutil
from pathlib import Path

from evorl_deap.experiments import folder as fs

__all__ = ["COMPACT_FILES", "export_runs"]

#: The files of a run folder that an export copies as they are (those that exist); the
#: logbook is kept as ``logbook.jsonl.gz`` (``logbook.csv`` holds the same rows).
COMPACT_FILES = (fs.CONFIG, fs.SUMMARY, fs.TREE, fs.TREE_RENDER)


def export_runs(paths: list[str | Path], dest: str | Path) -> list[Path]:
    """Copy the compact files (:data:`COMPACT_FILES` and the gzip-packed logbook) of every
    finished run at or below ``paths`` into ``dest/<run folder name>/``.

    Unfinished runs are left out; a run already exported with the same files is left as it
    is; never a checkpoint or a learned state.

    :returns: the run folders under ``dest`` that were written or changed.
    :raises FolderError: if ``paths`` hold no run folder, two finished runs share a folder
        name, or ``dest`` cannot be written.
    """
    dest = Path(dest)
    sources = [f for f in fs.find_runs(paths) if fs.is_finished(f)]
    names: dict[str, Path] = {}
    for f in sources:
        if f.name in names:
            raise fs.FolderError(f"two finished runs are both named {f.name}: {names[f.name]} "
                                 f"and {f}; export them into different folders")
        names[f.name] = f
    written = []
    for name, src in sorted(names.items()):
        target = dest / name
        try:
            changed = _copy_compact(src, target)
        except OSError as exc:
            raise fs.FolderError(f"cannot write {target}: {exc.strerror or exc}") from None
        if changed:
            written.append(target)
    return written


def _copy_compact(src: Path, target: Path) -> bool:
    """Copy one run's compact files; True if anything was written."""
    changed = False
    for file in COMPACT_FILES:
        if not (src / file).exists():
            continue
        if (target / file).exists() and filecmp.cmp(src / file, target / file, shallow=False):
            continue
        target.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src / file, target / file)
        changed = True
    logbook = (src / fs.LOGBOOK_JSONL).read_bytes() if (src / fs.LOGBOOK_JSONL).exists() \
        else None
    packed = target / fs.LOGBOOK_JSONL_GZ
    if logbook is not None and (not packed.exists()
                                or gzip.decompress(packed.read_bytes()) != logbook):
        target.mkdir(parents=True, exist_ok=True)
        # mtime 0: the same logbook packs to the same bytes, so a re-export changes nothing.
        packed.write_bytes(gzip.compress(logbook, compresslevel=9, mtime=0))
        changed = True
    return changed
