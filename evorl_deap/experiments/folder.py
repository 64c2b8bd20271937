"""A run folder's ownership: which files are the run's, and making a folder ready for a run.

A run knows its own files: ``manifest.json`` lists every file the run (and its report) wrote,
and ``force`` removes exactly those, so a user's notes or figures in the folder survive.
Nothing is overwritten without ``force``, and ``resume`` never restarts a run silently. The
files themselves (their names, writing and reading them) are in
:mod:`~evorl_deap.experiments.run_files`, whose names this module also exports.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

from evorl_deap.experiments import run_files
from evorl_deap.experiments.run_files import (  # noqa: F401 (re-exported, see __all__)
    CHECKPOINT,
    CONFIG,
    LEARNED,
    LOGBOOK_CSV,
    LOGBOOK_JSONL,
    LOGBOOK_JSONL_GZ,
    MANIFEST,
    RUN_FILES,
    SUMMARY,
    SUMMARY_KEYS,
    TREE,
    TREE_DOT,
    TREE_PNG,
    TREE_RENDER,
    FolderError,
    find_runs,
    flatten_logbook,
    is_finished,
    read_config,
    read_logbook,
    read_summary,
    write_json,
    write_logbook,
    write_tree_picture,
)
from evorl_deap.experiments.spec import RunConfig

#: The files' names and readers stay importable from here, where they began.
__all__ = [*run_files.__all__, "check_output", "claim", "discard_new_run", "prepare_folder"]


def claim(folder: str | os.PathLike, *names: str) -> None:
    """Record ``names`` (paths relative to ``folder``) in the run's manifest before they are
    written, so that ``force`` later removes them and nothing else."""
    folder = Path(folder)
    owned = _manifest(folder)
    added = [n for n in names if n not in owned]
    if added:
        write_json(folder / MANIFEST, {"files": sorted({*owned, *added, MANIFEST})})


def _manifest(folder: Path) -> list[str]:
    path = folder / MANIFEST
    if not path.exists():
        return []
    try:
        files = json.loads(path.read_text(encoding="utf-8"))["files"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise FolderError(f"{path} is not a readable manifest: {exc}") from None
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        raise FolderError(f"{path} is not a manifest (a list of file names)")
    return files


def _owned_paths(folder: Path, fallback: bool = True) -> list[Path]:
    """The files ``force`` may remove: the manifest's (inside ``folder`` only), else (with
    ``fallback``) the run's own names."""
    if (folder / MANIFEST).exists():
        names = _manifest(folder)
    else:
        names = list(RUN_FILES) if fallback else []
    root = folder.resolve()
    paths = []
    for name in names:
        path = (folder / name)
        if path.resolve().parent != root and root not in path.resolve().parents:
            raise FolderError(f"{folder / MANIFEST} lists {name!r}, outside the run folder")
        paths.append(path)
    return paths


def _remove_owned(folder: Path, fallback: bool = True) -> None:
    paths = _owned_paths(folder, fallback)
    for path in paths:
        if path.is_file() or path.is_symlink():
            path.unlink()
    parents = sorted({p.parent for p in paths if p.parent != folder}, key=lambda p: -len(p.parts))
    for parent in parents:
        with contextlib.suppress(OSError):
            parent.rmdir()  # only when nothing of the user's is left in it


def check_output(path: str | os.PathLike, what: str = "--out") -> Path:
    """Refuse, before anything is written, an output folder that cannot be made or written.

    :raises FolderError: if ``path`` is empty, exists as a file, lies under a file, or is in
        a folder that is not writable.
    """
    if str(path).strip() == "":
        raise FolderError(f"{what} must name a folder; got an empty string")
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise FolderError(f"{what} {path} exists and is not a folder")
    probe = path
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise FolderError(f"{what} {path} cannot be created: {probe} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise FolderError(f"{what} {path} cannot be written: {probe} is not writable")
    return path


def _make(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FolderError(f"cannot create output folder {folder}: "
                          f"{exc.strerror or exc}") from None


def prepare_folder(folder: str | os.PathLike, config: RunConfig, *, resume: bool,
                   force: bool) -> str:
    """Make ``folder`` ready for ``config``; say what to do: ``"new"``, ``"resume"`` or
    ``"done"`` (finished already, with ``resume``).

    Nothing in a folder is overwritten without ``force``; with it, only the files the run
    wrote (its manifest) are removed. ``resume`` needs the run's checkpoint; it never
    restarts a run silently.

    :raises ValueError: if both ``resume`` and ``force`` are given.
    :raises FolderError: if the folder holds another run, this run without ``resume``, no
        checkpoint to resume from, or something that is not a run's (with ``force``).
    """
    if resume and force:
        raise ValueError("resume and force exclude each other: resume continues the run in "
                         "the folder, force replaces it; pass one")
    folder = check_output(folder)
    has_run = (folder / CONFIG).exists()
    if has_run and force:
        try:
            read_config(folder)
        except FolderError:
            raise FolderError(
                f"output folder {folder} holds a {CONFIG} that is not an evorl-deap run's; "
                f"refusing to replace it (choose another --out)"
            ) from None
        _remove_owned(folder)
        has_run = (folder / CONFIG).exists()
    if has_run:
        old = read_config(folder)
        if old != config:
            raise FolderError(
                f"output folder {folder} holds another run ({old.name}); choose another "
                f"--out, or pass --force to replace it"
            )
        if not resume:
            state = "a finished" if is_finished(folder) else "an unfinished"
            raise FolderError(
                f"output folder {folder} already holds {state} run of this configuration; "
                f"pass --resume to continue it or --force to start over"
            )
        if is_finished(folder):
            return "done"
        if not (folder / CHECKPOINT).exists():
            raise FolderError(
                f"cannot resume the run in {folder}: it has no {CHECKPOINT} (it stopped "
                f"before its first checkpoint); pass --force instead of --resume to start it "
                f"over"
            )
        return "resume"
    if resume:
        raise FolderError(f"nothing to resume in {folder}: it holds no run (no {CONFIG}); "
                          f"drop --resume to start one")
    if folder.exists() and any(folder.iterdir()):
        if not force:
            raise FolderError(
                f"output folder {folder} is not empty and holds no run; choose another "
                f"--out, or pass --force to write into it"
            )
        clash = sorted(n for n in RUN_FILES if (folder / n).exists())
        if clash:
            raise FolderError(
                f"output folder {folder} holds {', '.join(clash)}, which this run would "
                f"overwrite and did not write; move them or choose another --out"
            )
    _make(folder)
    return "new"


def discard_new_run(folder: str | os.PathLike, created: bool) -> None:
    """Undo a run that failed before its first checkpoint: remove the files it wrote, and the
    folder if this run created it and nothing else is in it. A rerun then starts cleanly."""
    folder = Path(folder)
    if (folder / CHECKPOINT).exists() or not folder.is_dir():
        return
    _remove_owned(folder, fallback=False)
    if created:
        with contextlib.suppress(OSError):
            folder.rmdir()
