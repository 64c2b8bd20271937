"""Atomic, verified checkpoints of an ``ea_evorl`` run.

A checkpoint holds everything a resumed run needs to continue exactly: the population with
fitness and learned states, the hall of fame, the logbook, the counters, and the random states
of Python, numpy and torch. It is a pickle behind a header with a SHA-256 of the payload and a
fingerprint of the run's configuration, so a truncated or corrupt file, or a checkpoint of
another configuration, is refused before anything is unpickled into the run. Checkpoints are
for resuming your own runs; share results as the run folder's text and npz files instead.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import random
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

__all__ = ["CheckpointError", "fingerprint", "load_checkpoint", "save_checkpoint",
           "random_states", "restore_random_states"]

_MAGIC = b"EVORL-DEAP-CHECKPOINT 1\n"


class CheckpointError(ValueError):
    """A checkpoint is corrupt, of another format, or of another configuration."""


def fingerprint(config: Any) -> str:
    """A stable digest of a run's configuration (its ``repr``)."""
    return hashlib.sha256(repr(config).encode()).hexdigest()


def random_states() -> dict[str, Any]:
    """The global random states a run depends on."""
    return {
        "python": random.getstate(),
        "numpy": np.random.get_state(),
        "torch": torch.get_rng_state(),
    }


def restore_random_states(states: dict[str, Any]) -> None:
    random.setstate(states["python"])
    np.random.set_state(states["numpy"])
    torch.set_rng_state(states["torch"])


def save_checkpoint(path: str | os.PathLike, payload: dict[str, Any], config_digest: str) -> None:
    """Write ``payload`` to ``path`` atomically (a temporary file, then ``os.replace``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    body = pickle.dumps(payload, protocol=pickle.HIGHEST_PROTOCOL)
    header = _MAGIC + config_digest.encode() + b"\n" + hashlib.sha256(body).hexdigest().encode()
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(header + b"\n" + body)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def load_checkpoint(path: str | os.PathLike, config_digest: str | None = None) -> dict[str, Any]:
    """Read a checkpoint, refusing a corrupt file or one of another configuration.

    :param config_digest: the :func:`fingerprint` of the resuming run's configuration; ``None``
        skips the configuration check.
    :raises CheckpointError: with a message that says what is wrong.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise CheckpointError(f"cannot read checkpoint {path}: {exc}") from exc
    if not data.startswith(_MAGIC):
        raise CheckpointError(f"{path} is not an evorl-deap checkpoint")
    try:
        digest_line, sum_line, body = data[len(_MAGIC):].split(b"\n", 2)
    except ValueError:
        raise CheckpointError(f"checkpoint {path} is truncated") from None
    if hashlib.sha256(body).hexdigest().encode() != sum_line:
        raise CheckpointError(f"checkpoint {path} is corrupt (its checksum does not match)")
    if config_digest is not None and digest_line.decode() != config_digest:
        raise CheckpointError(
            f"checkpoint {path} was written by a run with another configuration; "
            f"refusing to resume from it (start a new run or use the matching settings)"
        )
    return pickle.loads(body)
