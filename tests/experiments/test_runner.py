"""One run end to end, determinism, interrupt and resume, grids that skip finished runs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from evorl_deap.experiments import folder as fs
from evorl_deap.experiments.runner import Progress, run_grid, run_one
from evorl_deap.learners import load_state

from .conftest import tiny

EVO_FILES = {fs.CONFIG, fs.SUMMARY, fs.LOGBOOK_CSV, fs.LOGBOOK_JSONL, fs.CHECKPOINT, fs.TREE,
             fs.TREE_RENDER, fs.TREE_DOT, fs.TREE_PNG, fs.LEARNED, fs.MANIFEST}


@pytest.mark.parametrize("method, files", [
    ("eq", EVO_FILES),
    ("ea", EVO_FILES - {fs.LEARNED}),
    ("q", {fs.CONFIG, fs.SUMMARY, fs.LOGBOOK_CSV, fs.LOGBOOK_JSONL, fs.CHECKPOINT, fs.LEARNED,
           fs.MANIFEST}),
])
def test_run_writes_a_complete_folder(tmp_path, method, files):
    config = tiny(method=method)
    summary = run_one(config, tmp_path, progress=False)
    assert {p.name for p in tmp_path.iterdir()} == files
    assert json.loads((tmp_path / fs.SUMMARY).read_text()) == summary
    rows = fs.read_logbook(tmp_path)
    assert summary["status"] == "finished"
    assert summary["final_best"] == rows[-1]["fitness_max"]
    assert summary["episodes"] == rows[-1]["episodes"] <= config.budget
    assert fs.read_config(tmp_path) == config
    resolved = json.loads((tmp_path / fs.CONFIG).read_text())
    assert resolved["run"] == config.to_dict()
    if method != "q":  # the toolbox's resolved settings, with the run's sizes applied
        assert resolved["preset_params"]["population_size"] == config.population_size
        assert resolved["preset_params"]["eval_episodes"] == config.eval_episodes
    if method != "q":
        assert (tmp_path / fs.TREE).read_text().strip() == summary["best_tree"]
        assert len(rows) == config.ngen + 1
    if fs.LEARNED in files:
        state = load_state(tmp_path / fs.LEARNED)
        assert all(isinstance(v, np.ndarray) for v in state.values())


def test_same_seed_same_logbook(tmp_path):
    run_one(tiny(), tmp_path / "a", progress=False)
    run_one(tiny(), tmp_path / "b", progress=False)
    run_one(tiny(seed=3), tmp_path / "c", progress=False)
    a, b, c = (fs.read_logbook(tmp_path / x) for x in "abc")
    assert a == b
    assert a != c


class _Stop(Exception):
    pass


def test_interrupt_then_resume_equals_uninterrupted(tmp_path, monkeypatch, capsys):
    config = tiny(budget=20)  # five generations
    run_one(config, tmp_path / "whole", progress=False)
    original = Progress.on_generation

    def interrupt_at_two(self, gen, population, logbook):
        original(self, gen, population, logbook)
        if gen == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(Progress, "on_generation", interrupt_at_two)
    with pytest.raises(KeyboardInterrupt):
        run_one(config, tmp_path / "cut", progress=False)
    assert not fs.is_finished(tmp_path / "cut")
    assert len(fs.read_logbook(tmp_path / "cut")) == 3
    with pytest.raises(fs.FolderError, match="--resume"):
        run_one(config, tmp_path / "cut", progress=False)
    monkeypatch.setattr(Progress, "on_generation", original)
    summary = run_one(config, tmp_path / "cut", resume=True, progress=False)
    assert fs.read_logbook(tmp_path / "cut") == fs.read_logbook(tmp_path / "whole")
    whole = fs.read_summary(tmp_path / "whole")
    assert summary["best_tree"] == whole["best_tree"]
    assert summary["final_best"] == whole["final_best"]


@pytest.mark.parametrize("method", ["q", "dqn"])
def test_rl_only_interrupt_then_resume_equals_uninterrupted(tmp_path, monkeypatch, method):
    config = tiny(method=method, budget=16, rewardless=0.3)  # four evaluations
    run_one(config, tmp_path / "whole", progress=False)
    original = Progress.on_eval

    def interrupt_at_one(self, point, logbook):
        original(self, point, logbook)
        if point == 1:
            raise KeyboardInterrupt

    monkeypatch.setattr(Progress, "on_eval", interrupt_at_one)
    with pytest.raises(KeyboardInterrupt):
        run_one(config, tmp_path / "cut", progress=False)
    assert len(fs.read_logbook(tmp_path / "cut")) == 2
    monkeypatch.setattr(Progress, "on_eval", original)
    summary = run_one(config, tmp_path / "cut", resume=True, progress=False)
    assert fs.read_logbook(tmp_path / "cut") == fs.read_logbook(tmp_path / "whole")
    assert summary["final_best"] == fs.read_summary(tmp_path / "whole")["final_best"]


def test_rl_only_progress_prints_one_line_per_evaluation(tmp_path, capsys):
    run_one(tiny(method="q"), tmp_path, progress=True)
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("eval ")]
    assert len(lines) == 3 and "greedy return" in lines[0]


def test_progress_prints_one_line_per_generation(tmp_path, capsys):
    run_one(tiny(), tmp_path, progress=True)
    out = capsys.readouterr().out
    lines = [line for line in out.splitlines() if line.startswith("gen ")]
    assert len(lines) == 3
    assert "best" in lines[0] and "instinct" in lines[0]


def test_grid_skips_finished_runs(tmp_path):
    configs = [tiny(method="eq", seed=s) for s in (0, 1)] + [tiny(method="q")]
    first = run_grid(configs, tmp_path)
    assert set(first.values()) == {"finished"}
    stamps = {c.name: (tmp_path / c.name / fs.SUMMARY).stat().st_mtime_ns for c in configs}
    extra = tiny(method="ea")
    second = run_grid(configs + [extra], tmp_path)
    assert second == {**{c.name: "skipped (finished before)" for c in configs},
                      extra.name: "finished"}
    assert stamps == {c.name: (tmp_path / c.name / fs.SUMMARY).stat().st_mtime_ns
                      for c in configs}


def test_grid_in_a_process_pool_matches_serial(tmp_path):
    configs = [tiny(method="eq", seed=s) for s in (0, 1)]
    run_grid(configs, tmp_path / "serial")
    run_grid(configs, tmp_path / "pool", workers=2)
    for c in configs:
        assert fs.read_logbook(tmp_path / "serial" / c.name) == \
            fs.read_logbook(tmp_path / "pool" / c.name)


def test_rl_only_is_evaluated_every_10_episodes(tmp_path, capsys):
    config = tiny(method="q", infancy_episodes=10, budget=80)  # a "generation" of 40 episodes
    assert config.eval_every == 10
    summary = run_one(config, tmp_path, progress=True)
    rows = fs.read_logbook(tmp_path)
    assert [r["episodes"] for r in rows] == list(range(10, 81, 10))
    assert summary["final_best"] == rows[-1]["fitness_max"]
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("eval ")]
    assert len(lines) == 2  # one line per 40 episodes, not per evaluation
    assert json.loads((tmp_path / fs.CONFIG).read_text())["eval_every"] == 10


def test_rl_only_resume_from_a_sparser_checkpoint_equals_uninterrupted(tmp_path, monkeypatch):
    config = tiny(method="q", infancy_episodes=10, budget=80, rewardless=0.3)
    run_one(config, tmp_path / "whole", progress=False)
    original = Progress.on_eval

    def interrupt_at_five(self, point, logbook):
        original(self, point, logbook)
        if point == 5:  # 60 episodes; the last checkpoint holds 40
            raise KeyboardInterrupt

    monkeypatch.setattr(Progress, "on_eval", interrupt_at_five)
    with pytest.raises(KeyboardInterrupt):
        run_one(config, tmp_path / "cut", progress=False)
    assert [r["episodes"] for r in fs.read_logbook(tmp_path / "cut")] == [10, 20, 30, 40]
    monkeypatch.setattr(Progress, "on_eval", original)
    run_one(config, tmp_path / "cut", resume=True, progress=False)
    assert fs.read_logbook(tmp_path / "cut") == fs.read_logbook(tmp_path / "whole")
    np.testing.assert_array_equal(load_state(tmp_path / "cut" / fs.LEARNED)["q"],
                                  load_state(tmp_path / "whole" / fs.LEARNED)["q"])
