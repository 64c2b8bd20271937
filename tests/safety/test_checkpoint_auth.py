"""Checkpoints are unpickled only under this user's key (evorl_deap/evolution/checkpoint.py)."""

from __future__ import annotations

import hashlib
import multiprocessing as mp
import os
import pickle
import stat

import pytest

from evorl_deap.evolution.checkpoint import (
    CheckpointError,
    key_path,
    load_checkpoint,
    save_checkpoint,
    verify_checkpoint,
)

from .payloads import Payload
from .payloads import forge_checkpoint as forge


@pytest.fixture
def own_key(tmp_path, monkeypatch):
    path = tmp_path / "keys" / "checkpoint.key"
    monkeypatch.setenv("EVORL_DEAP_KEY", str(path))
    return path


def test_key_is_created_0600_on_first_use(tmp_path, own_key):
    assert not own_key.exists()
    save_checkpoint(tmp_path / "run" / "ckpt.pkl", {"gen": 1}, "d")
    assert stat.S_IMODE(own_key.stat().st_mode) == 0o600
    assert stat.S_IMODE(own_key.parent.stat().st_mode) == 0o700
    assert len(bytes.fromhex(own_key.read_text().strip())) == 32
    first = own_key.read_text()
    save_checkpoint(tmp_path / "run" / "ckpt.pkl", {"gen": 2}, "d")
    assert own_key.read_text() == first  # made once, then reused
    assert load_checkpoint(tmp_path / "run" / "ckpt.pkl", "d") == {"gen": 2}


def _save_at_once(barrier, folder: str, i: int) -> None:
    barrier.wait()
    save_checkpoint(os.path.join(folder, f"{i}.pkl"), {"gen": i}, "d")


def test_processes_that_race_to_create_the_key_share_one(tmp_path, own_key):
    """Grid workers making their first checkpoints at once: none reads the key half written
    (it is linked into place whole), and every checkpoint verifies under the one key."""
    ctx = mp.get_context("fork")
    barrier = ctx.Barrier(8)
    procs = [ctx.Process(target=_save_at_once, args=(barrier, str(tmp_path), i))
             for i in range(8)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
    assert [p.exitcode for p in procs] == [0] * 8
    assert [load_checkpoint(tmp_path / f"{i}.pkl", "d") for i in range(8)] == \
        [{"gen": i} for i in range(8)]
    assert sorted(p.name for p in own_key.parent.iterdir()) == ["checkpoint.key"]


def test_key_location_without_the_variable(tmp_path, monkeypatch):
    monkeypatch.delenv("EVORL_DEAP_KEY", raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))
    assert key_path() == tmp_path / "xdg" / "evorl-deap" / "checkpoint.key"
    monkeypatch.delenv("XDG_CONFIG_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert key_path() == tmp_path / "home" / ".config" / "evorl-deap" / "checkpoint.key"
    save_checkpoint(tmp_path / "ckpt.pkl", {"gen": 0}, "d")
    assert key_path().exists()


@pytest.mark.parametrize("version", [1, 2])
def test_forged_checkpoint_is_refused_before_unpickling(tmp_path, own_key, version):
    save_checkpoint(tmp_path / "mine.pkl", {"gen": 0}, "d")  # this user has a key
    ckpt, ran = tmp_path / "checkpoint.pkl", tmp_path / "code-ran"
    forge(ckpt, Payload(ran), version=version)
    with pytest.raises(CheckpointError) as info:
        load_checkpoint(ckpt, "d")
    message = str(info.value)
    assert str(ckpt) in message and "--trust-checkpoint" in message and "\n" not in message
    assert not ran.exists()


def test_a_file_of_another_key_needs_trust(tmp_path, monkeypatch):
    ckpt = tmp_path / "ckpt.pkl"
    monkeypatch.setenv("EVORL_DEAP_KEY", str(tmp_path / "other-machine.key"))
    save_checkpoint(ckpt, {"gen": 4}, "d")
    monkeypatch.setenv("EVORL_DEAP_KEY", str(tmp_path / "this-machine.key"))
    with pytest.raises(CheckpointError, match="not signed with this user's key"):
        load_checkpoint(ckpt, "d")
    assert load_checkpoint(ckpt, "d", trust=True) == {"gen": 4}


def test_trust_still_checks_integrity_and_configuration(tmp_path, own_key):
    ckpt = tmp_path / "ckpt.pkl"
    save_checkpoint(ckpt, {"gen": 1, "blob": list(range(50))}, "d")
    data = bytearray(ckpt.read_bytes())
    data[-5] ^= 0xFF
    ckpt.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(ckpt, "d", trust=True)
    save_checkpoint(ckpt, {"gen": 1}, "d")
    with pytest.raises(CheckpointError, match="another configuration"):
        load_checkpoint(ckpt, "e", trust=True)


def test_mac_covers_the_configuration_line(tmp_path, own_key):
    ckpt = tmp_path / "ckpt.pkl"
    save_checkpoint(ckpt, {"gen": 1}, "aaaa")
    ckpt.write_bytes(ckpt.read_bytes().replace(b"aaaa", b"bbbb", 1))
    with pytest.raises(CheckpointError, match="not signed"):
        verify_checkpoint(ckpt, "bbbb")


def test_recomputed_checksum_does_not_help_a_tampered_body(tmp_path, own_key):
    ckpt, ran = tmp_path / "ckpt.pkl", tmp_path / "code-ran"
    save_checkpoint(ckpt, {"gen": 1}, "d")
    magic, digest, _, mac, _ = ckpt.read_bytes().split(b"\n", 4)
    body = pickle.dumps(Payload(ran))
    ckpt.write_bytes(b"\n".join([magic, digest, hashlib.sha256(body).hexdigest().encode(),
                                 mac]) + b"\n" + body)
    with pytest.raises(CheckpointError, match="not signed"):
        load_checkpoint(ckpt, "d")
    assert not ran.exists()


def test_a_bad_key_file_is_one_line(tmp_path, own_key):
    own_key.parent.mkdir()
    own_key.write_text("not a key\n")
    with pytest.raises(CheckpointError, match=f"checkpoint key {own_key} is not a key"):
        save_checkpoint(tmp_path / "ckpt.pkl", {"gen": 1}, "d")


def test_checkpoint_mode_follows_the_umask(tmp_path, own_key):
    old = os.umask(0o022)
    try:
        save_checkpoint(tmp_path / "ckpt.pkl", {"gen": 1}, "d")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "ckpt.pkl").stat().st_mode) == 0o644
