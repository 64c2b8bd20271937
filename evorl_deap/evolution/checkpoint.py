"""Atomic, authenticated checkpoints of an ``ea_evorl`` or ``rl_only`` run.

A checkpoint holds everything a resumed run needs to continue exactly: the population with
fitness and learned states, the hall of fame, the logbook, the counters, and the random states
of Python, numpy and (where the process imported it) torch. It is a pickle, and unpickling runs
code, so the pickle sits behind a header with an HMAC-SHA256 of the configuration fingerprint
and the payload under a secret key of this user (:func:`key_path`: created with mode 0600 on
first use, outside any run folder). Nothing is unpickled unless the MAC matches: a forged,
truncated or corrupt file, one written under another key, or one of another configuration, is
refused with a :class:`CheckpointError` that names the file. A checkpoint you moved from
another machine (another key) loads only with ``trust=True`` (the CLI's
``--trust-checkpoint``); its integrity is still checked with the plain SHA-256 in the header.
Checkpoints are for resuming your own runs; share results as the run folder's text and npz
files instead.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import pickle
import random
import secrets
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["CheckpointError", "KEY_ENV", "TRUST_HINT", "file_mode", "fingerprint", "key_path",
           "load_checkpoint", "save_checkpoint", "random_states", "restore_random_states",
           "verify_checkpoint"]

_MAGIC_V1 = b"EVORL-DEAP-CHECKPOINT 1\n"
_MAGIC = b"EVORL-DEAP-CHECKPOINT 2\n"
#: Environment variable naming the key file (default: see :func:`key_path`).
KEY_ENV = "EVORL_DEAP_KEY"
#: How a refusal says to trust a checkpoint anyway (the CLI flag and the Python keyword).
TRUST_HINT = "--trust-checkpoint (trust_checkpoint=True in Python)"
_KEY_BYTES = 32


class CheckpointError(ValueError):
    """A checkpoint is corrupt, of another format, or of another configuration."""


def fingerprint(config: Any) -> str:
    """A stable digest of a run's configuration (its ``repr``)."""
    return hashlib.sha256(repr(config).encode()).hexdigest()


def random_states() -> dict[str, Any]:
    """The global random states a run depends on: Python's, numpy's, and torch's where the
    process has imported torch (a process that has not cannot have drawn from it)."""
    states = {"python": random.getstate(), "numpy": np.random.get_state()}
    torch = sys.modules.get("torch")
    if torch is not None:
        states["torch"] = torch.get_rng_state()
    return states


def restore_random_states(states: dict[str, Any]) -> None:
    """Set the global random states :func:`random_states` returned."""
    random.setstate(states["python"])
    np.random.set_state(states["numpy"])
    if "torch" in states:
        import torch

        torch.set_rng_state(states["torch"])


def key_path() -> Path:
    """The checkpoint key file: ``$EVORL_DEAP_KEY`` if set, else
    ``$XDG_CONFIG_HOME/evorl-deap/checkpoint.key`` (``~/.config/...`` without it)."""
    given = os.environ.get(KEY_ENV)
    if given:
        return Path(given).expanduser()
    config = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(config) / "evorl-deap" / "checkpoint.key"


def _key() -> bytes:
    """This user's secret key, created (mode 0600, in a 0700 folder) on first use."""
    path = key_path()
    for _ in range(2):
        try:
            text = path.read_text(encoding="ascii").strip()
        except FileNotFoundError:
            _create_key(path)
            continue
        except (OSError, UnicodeDecodeError) as exc:
            raise CheckpointError(f"cannot read the checkpoint key {path}: {exc}") from None
        try:
            key = bytes.fromhex(text)
        except ValueError:
            key = b""
        if len(key) < _KEY_BYTES:
            raise CheckpointError(
                f"checkpoint key {path} is not a key written by evorl-deap (expected "
                f"{2 * _KEY_BYTES} hex digits); move it away to create a new one"
            )
        return key
    raise CheckpointError(f"cannot create the checkpoint key {path}")


def _create_key(path: Path) -> None:
    """Write a new key at ``path`` unless one exists. The key is written whole into a private
    temporary file and then linked into place, so a process that finds the file (one racing
    us to create it) never reads it half written; if another process linked its key first,
    that key stands."""
    try:
        path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".checkpoint-key-", dir=path.parent)
    except OSError as exc:
        raise CheckpointError(
            f"cannot create the checkpoint key {path}: {exc.strerror or exc}; set "
            f"{KEY_ENV} to a writable path"
        ) from None
    try:  # mkstemp's file is the user's alone (0600)
        with os.fdopen(fd, "w", encoding="ascii") as f:
            f.write(secrets.token_hex(_KEY_BYTES) + "\n")
        os.link(tmp, path)
    except FileExistsError:
        pass  # another process created it first: read theirs
    except OSError as exc:
        raise CheckpointError(
            f"cannot create the checkpoint key {path}: {exc.strerror or exc}; set "
            f"{KEY_ENV} to a writable path"
        ) from None
    finally:
        os.unlink(tmp)


def _mac(key: bytes, config_digest: bytes, body: bytes) -> bytes:
    return hmac.new(key, config_digest + b"\n" + body, hashlib.sha256).hexdigest().encode()


def file_mode() -> int:
    """The mode a plain new file gets here: ``0o666`` minus the process umask."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def save_checkpoint(path: str | os.PathLike, payload: dict[str, Any], config_digest: str) -> None:
    """Write ``payload`` to ``path`` atomically (a temporary file, then ``os.replace``),
    authenticated with this user's key (:func:`key_path`)."""
    path = Path(path)
    key = _key()
    path.parent.mkdir(parents=True, exist_ok=True)
    body = pickle.dumps(payload, protocol=pickle.HIGHEST_PROTOCOL)
    digest = config_digest.encode()
    header = (_MAGIC + digest + b"\n" + hashlib.sha256(body).hexdigest().encode() + b"\n"
              + _mac(key, digest, body))
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        if hasattr(os, "fchmod"):
            os.fchmod(fd, file_mode())
        with os.fdopen(fd, "wb") as f:
            f.write(header + b"\n" + body)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def verify_checkpoint(path: str | os.PathLike, config_digest: str | None = None, *,
                      trust: bool = False) -> bytes:
    """Check a checkpoint without unpickling anything; return its pickled payload.

    :param config_digest: the :func:`fingerprint` of the resuming run's configuration; ``None``
        skips the configuration check.
    :param trust: accept a checkpoint written under another key (or by evorl-deap 0.1 before
        checkpoints were authenticated); its checksum must still match.
    :raises CheckpointError: one line that names the file and says what is wrong.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise CheckpointError(f"cannot read checkpoint {path}: {exc.strerror or exc}") from None
    if data.startswith(_MAGIC_V1):
        if not trust:
            raise CheckpointError(
                f"checkpoint {path} was written before checkpoints were authenticated; "
                f"refusing to unpickle it; if you wrote it yourself, pass {TRUST_HINT}"
            )
        parts = data[len(_MAGIC_V1):].split(b"\n", 2)
        parts.insert(2, b"")
    elif data.startswith(_MAGIC):
        parts = data[len(_MAGIC):].split(b"\n", 3)
    else:
        raise CheckpointError(f"{path} is not an evorl-deap checkpoint")
    if len(parts) != 4:
        raise CheckpointError(f"checkpoint {path} is truncated")
    digest_line, sum_line, mac_line, body = parts
    if not trust and not hmac.compare_digest(_mac(_key(), digest_line, body), mac_line):
        raise CheckpointError(
            f"checkpoint {path} is not signed with this user's key ({key_path()}): it was "
            f"altered, or written on another machine or by another user; refusing to unpickle "
            f"it; if you trust its origin, pass {TRUST_HINT}"
        )
    if not hmac.compare_digest(hashlib.sha256(body).hexdigest().encode(), sum_line):
        raise CheckpointError(f"checkpoint {path} is corrupt (its checksum does not match)")
    if config_digest is not None and digest_line.decode(errors="replace") != config_digest:
        raise CheckpointError(
            f"checkpoint {path} was written by a run with another configuration; "
            f"refusing to resume from it (start a new run or use the matching settings)"
        )
    return body


def load_checkpoint(path: str | os.PathLike, config_digest: str | None = None, *,
                    trust: bool = False) -> dict[str, Any]:
    """Read a checkpoint: :func:`verify_checkpoint` (with the same arguments), then unpickle.

    :raises CheckpointError: as :func:`verify_checkpoint`, or if this version of the code
        cannot unpickle it.
    """
    body = verify_checkpoint(path, config_digest, trust=trust)
    try:
        return pickle.loads(body)
    except Exception as exc:  # a trusted file from another version of the code
        raise CheckpointError(
            f"checkpoint {path} cannot be read by this version of evorl-deap: "
            f"{type(exc).__name__}: {exc}"
        ) from None
