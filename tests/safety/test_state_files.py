"""Learned-state files are checked before use (evorl_deap/learners/state.py) and a run folder
knows its own files (evorl_deap/experiments/folder.py)."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest
from gymnasium import spaces

from evorl_deap.experiments import folder as fs
from evorl_deap.learners import QLearner, check_state, load_state, save_state

BOX = spaces.Box(-1.0, 1.0, (2,), np.float32)


@pytest.fixture
def like():
    return QLearner(bins=3).build(BOX, spaces.Discrete(3), seed=0).get_state()


def test_round_trip_with_like(tmp_path, like):
    save_state(tmp_path / "s.npz", like)
    back = load_state(tmp_path / "s.npz", like=like)
    assert back.keys() == like.keys()
    for key in like:
        np.testing.assert_array_equal(back[key], like[key])


@pytest.mark.parametrize("change, message", [
    (lambda s: s.pop("visits"), r"missing keys \['visits'\]"),
    (lambda s: s.update(extra=np.zeros(1)), r"unexpected keys \['extra'\]"),
    (lambda s: s.update(q=np.zeros((2, 2))), r"'q' has shape \(2, 2\); this learner needs "
                                              r"\(9, 3\)"),
    (lambda s: s.update(q=np.full((9, 3), np.inf)), r"'q' holds 27 non-finite value"),
    (lambda s: s.update(q=np.zeros((9, 3), dtype=complex)), "'q' has dtype complex128"),
])
def test_a_state_that_does_not_fit_names_the_file(tmp_path, like, change, message):
    state = dict(like)
    change(state)
    path = tmp_path / "s.npz"
    np.savez(path, **state)
    with pytest.raises(ValueError, match=f"learned-state file {path}.*{message}"):
        load_state(path, like=like)


def test_shapes_are_checked_from_the_headers_before_data_is_read(tmp_path, like):
    path = tmp_path / "s.npz"
    save_state(path, {**like, "q": np.zeros((9, 3))})
    with zipfile.ZipFile(path) as zf:  # damage q's data but keep its header
        members = {n: zf.read(n) for n in zf.namelist()}
    members["q.npy"] = members["q.npy"][:128]
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    with pytest.raises(ValueError, match="this learner needs"):
        load_state(path, like={**like, "q": np.zeros((4, 4))})
    with pytest.raises(ValueError, match=f"learned-state file {path}"):
        load_state(path, like=like)


@pytest.mark.parametrize("rows", [0, 5, 2000])
def test_replay_rows_may_number_any_but_keep_their_width(tmp_path, rows):
    from evorl_deap.learners import DQNLearner

    learner = DQNLearner(hidden=(4,)).build(BOX, spaces.Discrete(2), seed=0)
    like = learner.get_state()
    assert like["replay.obs"].shape == (0, 2)
    state = {**like, "replay.obs": np.zeros((rows, 2), np.float32),
             "replay.next_obs": np.zeros((rows, 2), np.float32)}
    for key in ("action", "reward", "discount", "terminated"):
        state[f"replay.{key}"] = np.zeros(rows, like[f"replay.{key}"].dtype)
    save_state(tmp_path / "s.npz", state)
    assert load_state(tmp_path / "s.npz", like=like)["replay.obs"].shape == (rows, 2)
    wide = {**state, "replay.obs": np.zeros((rows, 3), np.float32)}
    np.savez(tmp_path / "w.npz", **wide)
    with pytest.raises(ValueError, match=r"'replay.obs' has shape \(\d+, 3\); this learner needs"):
        load_state(tmp_path / "w.npz", like=like)


def test_check_state_without_like():
    check_state({"a": np.arange(3)})
    with pytest.raises(ValueError, match="where: 'a' holds 1 non-finite"):
        check_state({"a": np.array([1.0, np.nan])}, where="where")


def test_claim_keeps_one_sorted_manifest(tmp_path):
    fs.claim(tmp_path, "b.txt", "report/a.md")
    fs.claim(tmp_path, "b.txt", "c.txt")
    files = json.loads((tmp_path / fs.MANIFEST).read_text())["files"]
    assert files == ["b.txt", "c.txt", fs.MANIFEST, "report/a.md"]


def test_a_manifest_cannot_point_outside_its_folder(tmp_path):
    from evorl_deap.experiments.spec import RunConfig

    run = tmp_path / "run"
    run.mkdir()
    (tmp_path / "precious.txt").write_text("mine")
    config = RunConfig(budget=12, population_size=4, infancy_episodes=1, eval_episodes=2)
    fs.write_json(run / fs.CONFIG, {"run": config.to_dict()})
    fs.write_json(run / fs.MANIFEST, {"files": ["../precious.txt"]})
    with pytest.raises(fs.FolderError, match="outside the run folder"):
        fs.prepare_folder(run, config, resume=False, force=True)
    assert (tmp_path / "precious.txt").read_text() == "mine"
