"""Run-folder rules: nothing is overwritten without force (evorl_deap/experiments/folder.py)."""

from __future__ import annotations

import json

import pytest
from deap import tools

from evorl_deap.evolution.checkpoint import save_checkpoint
from evorl_deap.experiments import folder as fs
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


def test_logbook_round_trip(tmp_path):
    logbook = tools.Logbook()
    logbook.record(gen=0, nevals=4, episodes=4, fitness={"avg": 1.5, "max": 2.0})
    logbook.record(gen=1, nevals=4, episodes=8, fitness={"avg": 2.5, "max": float("nan")})
    fs.write_logbook(tmp_path, logbook)
    rows = fs.read_logbook(tmp_path)
    assert rows == [
        {"gen": 0, "nevals": 4, "episodes": 4, "fitness_avg": 1.5, "fitness_max": 2.0},
        {"gen": 1, "nevals": 4, "episodes": 8, "fitness_avg": 2.5, "fitness_max": None},
    ]
    csv_lines = (tmp_path / fs.LOGBOOK_CSV).read_text().splitlines()
    assert csv_lines[0] == "gen,nevals,episodes,fitness_avg,fitness_max"
    assert csv_lines[1] == "0,4,4,1.5,2.0"


def test_read_config_errors(tmp_path):
    with pytest.raises(fs.FolderError, match="not a run folder"):
        fs.read_config(tmp_path)
    (tmp_path / fs.CONFIG).write_text(json.dumps({"run": {"method": "zz"}}))
    with pytest.raises(fs.FolderError, match="not a readable run config"):
        fs.read_config(tmp_path)
    with pytest.raises(fs.FolderError, match="no finished run"):
        fs.read_summary(tmp_path)


def test_find_runs(tmp_path, two_cell_runs):
    found = fs.find_runs([two_cell_runs])
    assert len(found) == 10
    assert fs.find_runs([found[0]]) == [found[0]]
    with pytest.raises(fs.FolderError, match="no such run folder"):
        fs.find_runs([tmp_path / "missing"])
    with pytest.raises(fs.FolderError, match="holds no run folder"):
        fs.find_runs([tmp_path])
