import random

import numpy as np
import pytest
import torch

from evorl_deap.evolution.checkpoint import (
    CheckpointError,
    fingerprint,
    load_checkpoint,
    random_states,
    restore_random_states,
    save_checkpoint,
)


def test_round_trip(tmp_path):
    path = tmp_path / "run" / "ckpt.pkl"
    payload = {"gen": 3, "q": np.arange(6.0).reshape(2, 3)}
    save_checkpoint(path, payload, fingerprint(("cfg", 1)))
    back = load_checkpoint(path, fingerprint(("cfg", 1)))
    assert back["gen"] == 3
    np.testing.assert_array_equal(back["q"], payload["q"])
    assert [p.name for p in path.parent.iterdir()] == ["ckpt.pkl"], "temporary file left behind"


def test_overwrite_is_atomic_and_replaces(tmp_path):
    path = tmp_path / "ckpt.pkl"
    save_checkpoint(path, {"gen": 1}, "d")
    save_checkpoint(path, {"gen": 2}, "d")
    assert load_checkpoint(path, "d")["gen"] == 2


def test_other_configuration_is_refused(tmp_path):
    path = tmp_path / "ckpt.pkl"
    save_checkpoint(path, {"gen": 1}, fingerprint("a"))
    with pytest.raises(CheckpointError, match="another configuration"):
        load_checkpoint(path, fingerprint("b"))


def test_corrupt_file_is_refused(tmp_path):
    path = tmp_path / "ckpt.pkl"
    save_checkpoint(path, {"gen": 1, "blob": list(range(100))}, "d")
    data = bytearray(path.read_bytes())
    data[-10] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(path, "d")


def test_truncated_and_foreign_files_are_refused(tmp_path):
    path = tmp_path / "ckpt.pkl"
    save_checkpoint(path, {"gen": 1}, "d")
    path.write_bytes(path.read_bytes()[:30])
    with pytest.raises(CheckpointError):
        load_checkpoint(path, "d")
    path.write_bytes(b"hello")
    with pytest.raises(CheckpointError, match="not an evorl-deap checkpoint"):
        load_checkpoint(path)
    with pytest.raises(CheckpointError, match="cannot read"):
        load_checkpoint(tmp_path / "missing.pkl")


def test_random_states_restore_all_three():
    random.seed(1)
    np.random.seed(1)
    torch.manual_seed(1)
    states = random_states()
    first = (random.random(), np.random.rand(), torch.rand(1).item())
    restore_random_states(states)
    assert (random.random(), np.random.rand(), torch.rand(1).item()) == first


def test_random_states_without_torch_leave_its_generator_alone():
    # A process that never imported torch saves no torch state; restoring it touches only
    # Python's and numpy's generators.
    states = {k: v for k, v in random_states().items() if k != "torch"}
    first = (random.random(), np.random.rand())
    torch.manual_seed(7)
    expected = torch.rand(1).item()
    torch.manual_seed(7)
    restore_random_states(states)
    assert (random.random(), np.random.rand(), torch.rand(1).item()) == (*first, expected)
