"""Compact exports of finished runs (evorl_deap/experiments/export.py)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from evorl_deap.experiments import folder as fs
from evorl_deap.experiments import run_files
from evorl_deap.experiments.export import COMPACT_FILES, export_runs
from evorl_deap.experiments.policy import load_policy
from evorl_deap.experiments.report import write_report
from evorl_deap.experiments.runner import run_one

from .conftest import tiny


def test_export_keeps_what_a_report_needs_and_no_checkpoint_or_learned_state(
        two_cell_runs, tmp_path):
    dest = tmp_path / "compact"
    written = export_runs([two_cell_runs], dest)
    finished = [f for f in fs.find_runs([two_cell_runs]) if fs.is_finished(f)]
    assert sorted(p.name for p in written) == sorted(f.name for f in finished)
    for run in written:
        names = {p.name for p in run.iterdir()}
        assert names <= {*COMPACT_FILES, fs.LOGBOOK_JSONL_GZ}
        assert {fs.CONFIG, fs.SUMMARY, fs.LOGBOOK_JSONL_GZ} <= names
        assert fs.read_logbook(run) == fs.read_logbook(two_cell_runs / run.name)
        assert fs.CHECKPOINT not in names and fs.LEARNED not in names
    full = write_report([two_cell_runs], tmp_path / "full")
    compact = write_report([dest], tmp_path / "from_compact")
    assert set(compact) == set(full)
    for name in ("table1.csv", "significance.csv", "tree_CartPole-v0.txt"):
        assert compact[name].read_text() == full[name].read_text()


def test_export_again_writes_nothing_and_leaves_unfinished_runs_out(two_cell_runs, tmp_path):
    src = tmp_path / "runs"
    shutil.copytree(two_cell_runs, src)
    unfinished = src / "CartPole-v0-eq-r00-paper-s0"
    (unfinished / fs.SUMMARY).unlink()
    dest = tmp_path / "compact"
    first = export_runs([src], dest)
    assert unfinished.name not in {p.name for p in first}
    assert export_runs([src], dest) == []
    (src / first[0].name / fs.TREE).write_text("a0\n")
    assert export_runs([src], dest) == [dest / first[0].name]
    assert (dest / first[0].name / fs.TREE).read_text() == "a0\n"


def test_two_finished_runs_of_one_name_are_refused(tmp_path):
    config = tiny(method="ea", seed=0)
    for root in ("a", "b"):
        run_one(config, tmp_path / root / config.name, progress=False)
    with pytest.raises(fs.FolderError, match="both named"):
        export_runs([tmp_path / "a", tmp_path / "b"], tmp_path / "compact")


def test_a_packed_logbook_that_unpacks_too_far_is_refused(two_cell_runs, tmp_path,
                                                            monkeypatch):
    dest = tmp_path / "compact"
    run = export_runs([two_cell_runs], dest)[0]
    monkeypatch.setattr(run_files, "MAX_LOGBOOK_BYTES", 100)
    with pytest.raises(fs.FolderError, match="unpacks to more than 100 bytes"):
        fs.read_logbook(run)
    (run / fs.LOGBOOK_JSONL_GZ).write_bytes(b"not gzip at all")
    monkeypatch.setattr(run_files, "MAX_LOGBOOK_BYTES", 2**20)
    with pytest.raises(fs.FolderError, match="cannot read the logbook"):
        fs.read_logbook(run)


def test_an_exported_run_draws_its_instinct_but_refuses_to_act(two_cell_runs, tmp_path):
    # without its learned state the agent would silently act with a fresh learner
    name = "CartPole-v0-eq-r30-paper-s0"
    export_runs([two_cell_runs / name], tmp_path)
    policy = load_policy(tmp_path / name)
    whole = load_policy(two_cell_runs / name)
    assert policy.cannot_act is not None and whole.cannot_act is None
    obs = np.zeros((5, 4), dtype=np.float32)
    assert np.array_equal(policy.instinct.batch(obs)[1], whole.instinct.batch(obs)[1])
    for act in (lambda: policy.rollout(1), lambda: policy.predict(obs[0]),
                lambda: policy.decide(obs[0]), lambda: policy.record_video(tmp_path / "a.gif")):
        with pytest.raises(ValueError, match="no learned state"):
            act()
    assert not (tmp_path / "a.gif").exists()
    assert whole.rollout(1)["returns"]
    ea = "CartPole-v0-ea-r00-paper-s0"
    export_runs([two_cell_runs / ea], tmp_path)
    assert load_policy(tmp_path / ea).rollout(1) == load_policy(two_cell_runs / ea).rollout(1)
