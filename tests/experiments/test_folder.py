"""Run-folder rules: nothing is overwritten without force (evorl_deap/experiments/folder.py)."""

from __future__ import annotations

import pytest

from evorl_deap.evolution.checkpoint import save_checkpoint
from evorl_deap.experiments import folder as fs
from evorl_deap.experiments import run_files as rf
from evorl_deap.experiments.runner import run_one

from .conftest import tiny


def test_new_folder_is_created(tmp_path):
    assert fs.prepare_folder(tmp_path / "a" / "b", tiny(), resume=False, force=False) == "new"
    assert (tmp_path / "a" / "b").is_dir()


def test_rules_for_a_folder_holding_a_run(tmp_path):
    config = tiny()
    run_one(config, tmp_path, progress=False)
    before = (tmp_path / fs.SUMMARY).read_text()
    # (same config?, resume, force) -> outcome
    with pytest.raises(fs.FolderError, match="already holds a finished run"):
        fs.prepare_folder(tmp_path, config, resume=False, force=False)
    assert fs.prepare_folder(tmp_path, config, resume=True, force=False) == "done"
    other = tiny(seed=5)
    with pytest.raises(fs.FolderError, match="holds another run"):
        fs.prepare_folder(tmp_path, other, resume=False, force=False)
    with pytest.raises(fs.FolderError, match="holds another run"):
        fs.prepare_folder(tmp_path, other, resume=True, force=False)
    assert (tmp_path / fs.SUMMARY).read_text() == before
    assert fs.prepare_folder(tmp_path, other, resume=False, force=True) == "new"
    assert not (tmp_path / fs.SUMMARY).exists()
    assert not (tmp_path / fs.CONFIG).exists()


def test_unfinished_run_needs_resume(tmp_path):
    config = tiny()
    fs.prepare_folder(tmp_path, config, resume=False, force=False)
    fs.write_json(tmp_path / fs.CONFIG, {"run": config.to_dict()})
    with pytest.raises(fs.FolderError, match="unfinished run"):
        fs.prepare_folder(tmp_path, config, resume=False, force=False)
    with pytest.raises(fs.FolderError, match="no checkpoint.pkl .* pass --force"):
        fs.prepare_folder(tmp_path, config, resume=True, force=False)
    save_checkpoint(tmp_path / fs.CHECKPOINT, {"gen": 0}, "d")
    assert fs.prepare_folder(tmp_path, config, resume=True, force=False) == "resume"


def test_foreign_files_are_kept_without_force(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(fs.FolderError, match="not empty"):
        fs.prepare_folder(tmp_path, tiny(), resume=False, force=False)
    fs.prepare_folder(tmp_path, tiny(), resume=False, force=True)
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_file_as_output_is_refused(tmp_path):
    target = tmp_path / "file"
    target.write_text("x")
    with pytest.raises(fs.FolderError, match="not a folder"):
        fs.prepare_folder(target, tiny(), resume=False, force=True)


def test_the_files_names_and_readers_are_importable_from_folder_too():
    assert [n for n in rf.__all__ if getattr(fs, n, None) is not getattr(rf, n)] == []
    assert set(rf.__all__) <= set(fs.__all__)
