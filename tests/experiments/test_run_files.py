"""The files of a run folder, written and read back (evorl_deap/experiments/run_files.py)."""

from __future__ import annotations

import json

import pytest
from deap import tools

from evorl_deap.experiments import run_files as rf


def test_logbook_round_trip(tmp_path):
    logbook = tools.Logbook()
    logbook.record(gen=0, nevals=4, episodes=4, fitness={"avg": 1.5, "max": 2.0})
    logbook.record(gen=1, nevals=4, episodes=8, fitness={"avg": 2.5, "max": float("nan")})
    rf.write_logbook(tmp_path, logbook)
    rows = rf.read_logbook(tmp_path)
    assert rows == [
        {"gen": 0, "nevals": 4, "episodes": 4, "fitness_avg": 1.5, "fitness_max": 2.0},
        {"gen": 1, "nevals": 4, "episodes": 8, "fitness_avg": 2.5, "fitness_max": None},
    ]
    csv_lines = (tmp_path / rf.LOGBOOK_CSV).read_text().splitlines()
    assert csv_lines[0] == "gen,nevals,episodes,fitness_avg,fitness_max"
    assert csv_lines[1] == "0,4,4,1.5,2.0"


def test_read_config_errors(tmp_path):
    with pytest.raises(rf.FolderError, match="not a run folder"):
        rf.read_config(tmp_path)
    (tmp_path / rf.CONFIG).write_text(json.dumps({"run": {"method": "zz"}}))
    with pytest.raises(rf.FolderError, match="not a readable run config"):
        rf.read_config(tmp_path)
    with pytest.raises(rf.FolderError, match="no finished run"):
        rf.read_summary(tmp_path)


def test_find_runs(tmp_path, two_cell_runs):
    found = rf.find_runs([two_cell_runs])
    assert len(found) == 10
    assert rf.find_runs([found[0]]) == [found[0]]
    with pytest.raises(rf.FolderError, match="no such run folder"):
        rf.find_runs([tmp_path / "missing"])
    with pytest.raises(rf.FolderError, match="holds no run folder"):
        rf.find_runs([tmp_path])
