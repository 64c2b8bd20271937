"""A grid's RL-only runs in lockstep (evorl_deap/experiments/lockstep_runs.py)."""

from __future__ import annotations

import shutil
import time
from types import SimpleNamespace

import numpy as np
import pytest

from evorl_deap.evolution import rl_lockstep
from evorl_deap.evolution.checkpoint import load_checkpoint as real_load
from evorl_deap.experiments import folder as fs
from evorl_deap.experiments import lockstep_runs, parallel
from evorl_deap.experiments.lockstep_runs import (
    group_checkpoint,
    group_key,
    lockstep_groups,
    run_lockstep,
)
from evorl_deap.experiments.runner import run_grid
from evorl_deap.experiments.status import episodes_done
from evorl_deap.learners import load_state

from .conftest import tiny

VOLATILE = {"wall_seconds", "session_episodes", "lockstep_members", "lockstep_wall_seconds"}


def q_runs(**kwargs):
    return [tiny(method="q", rewardless=share, seed=seed, **kwargs)
            for share in (0.0, 0.3) for seed in (0, 1)]


def same_run(a, b) -> None:
    sa, sb = fs.read_summary(a), fs.read_summary(b)
    assert {k: v for k, v in sa.items() if k not in VOLATILE} == \
        {k: v for k, v in sb.items() if k not in VOLATILE}
    assert fs.read_logbook(a) == fs.read_logbook(b)
    la, lb = load_state(a / fs.LEARNED), load_state(b / fs.LEARNED)
    assert set(la) == set(lb) and all(np.array_equal(la[k], lb[k]) for k in la)


@pytest.mark.parametrize("workers", [1, 2])
def test_a_grid_of_rl_only_runs_in_lockstep_equals_one_run_after_another(tmp_path, workers):
    configs = q_runs() + [tiny(method="eq", rewardless=0.3, seed=0)]
    run_grid(configs, tmp_path / "alone", lockstep=False)
    done = run_grid(configs, tmp_path / "lock", workers=workers)
    assert set(done.values()) == {"finished"}
    for config in configs:
        same_run(tmp_path / "alone" / config.name, tmp_path / "lock" / config.name)
    summary = fs.read_summary(tmp_path / "lock" / configs[0].name)
    assert summary["lockstep_members"] == 4 // workers
    assert "lockstep_members" not in fs.read_summary(tmp_path / "lock" / configs[-1].name)
    assert not list((tmp_path / "lock").rglob("lockstep-*.pkl"))  # checkpoints removed
    again = run_grid(configs, tmp_path / "lock")
    assert set(again.values()) == {"skipped (finished before)"}


def test_an_interrupted_group_resumes_to_the_same_runs(tmp_path, monkeypatch):
    configs = q_runs(budget=24)
    run_grid(configs, tmp_path / "alone", lockstep=False)
    calls = []
    real = lockstep_runs.Progress.on_eval

    def stop(self, point, logbook):
        calls.append(point)
        real(self, point, logbook)
        if len(calls) == 3 * len(configs):
            raise KeyboardInterrupt

    monkeypatch.setattr(lockstep_runs.Progress, "on_eval", stop)
    with pytest.raises(KeyboardInterrupt):
        run_lockstep(configs, tmp_path / "lock")
    assert group_checkpoint(tmp_path / "lock", configs).exists()
    before = {c.name: episodes_done(tmp_path / "lock" / c.name) for c in configs}
    assert all(0 < n < 24 for n in before.values())
    monkeypatch.setattr(lockstep_runs.Progress, "on_eval", real)
    done = run_grid(configs, tmp_path / "lock")
    assert set(done.values()) == {"finished"}
    for config in configs:
        same_run(tmp_path / "alone" / config.name, tmp_path / "lock" / config.name)
        # the sitting that finished it trained the rest, as its time says
        summary = fs.read_summary(tmp_path / "lock" / config.name)
        assert summary["session_episodes"] == 24 - before[config.name]


def _low_threshold(monkeypatch):
    # CartPole-v0's greedy returns of these tiny Q-learners stay near 9: seed 1 at 30%
    # reaches 10 at its fourth evaluation (episode 16), the others at their 7th or 13th
    real = rl_lockstep.env_spec
    monkeypatch.setattr(rl_lockstep, "env_spec", lambda env_id: SimpleNamespace(
        **{**vars(real(env_id)), "reward_threshold": 10.0}))


def test_a_member_that_stops_solved_is_kept_at_once_and_the_group_resumes_whole(
        tmp_path, monkeypatch):
    _low_threshold(monkeypatch)
    configs = q_runs(budget=60, stop_when_solved=True)
    early = configs[3]
    run_grid(configs, tmp_path / "alone", lockstep=False)
    assert len(fs.read_logbook(tmp_path / "alone" / early.name)) == 4
    real = lockstep_runs.Progress.on_eval

    def stop(self, point, logbook):
        real(self, point, logbook)
        if len(logbook) == 6:
            raise KeyboardInterrupt

    monkeypatch.setattr(lockstep_runs.Progress, "on_eval", stop)
    with pytest.raises(KeyboardInterrupt):
        run_grid(configs, tmp_path / "lock")
    lock = tmp_path / "lock"
    assert [fs.is_finished(lock / c.name) for c in configs] == [False, False, False, True]
    same_run(tmp_path / "alone" / early.name, lock / early.name)
    kept = (lock / early.name / fs.SUMMARY).read_bytes()
    monkeypatch.setattr(lockstep_runs.Progress, "on_eval", real)
    done = run_grid(configs, lock)
    assert done[early.name] == "skipped (finished before)"
    assert {done[c.name] for c in configs if c != early} == {"finished"}
    assert (lock / early.name / fs.SUMMARY).read_bytes() == kept
    for config in configs:
        same_run(tmp_path / "alone" / config.name, lock / config.name)
        # resumed whole: a restart of the three left would have been a group of three
        assert fs.read_summary(lock / config.name)["lockstep_members"] == 4
    assert not list(lock.rglob("lockstep-*.pkl"))


def test_a_grid_hears_of_each_member_as_it_stops_not_when_its_group_ends(
        tmp_path, monkeypatch):
    _low_threshold(monkeypatch)
    configs = q_runs(budget=60, stop_when_solved=True)
    heard = []

    def on_done(name, status):
        heard.append((name, status, [fs.is_finished(tmp_path / c.name) for c in configs]))

    done = run_grid(configs, tmp_path, on_done=on_done)
    assert set(done.values()) == {"finished"}
    assert sorted(name for name, _, _ in heard) == sorted(c.name for c in configs)
    name, status, finished = heard[0]
    assert (name, status) == (configs[3].name, "finished")  # solved first, at episode 16
    assert finished == [False, False, False, True]  # its folder whole, the others training


def test_a_serial_grid_reports_each_runs_episodes_as_it_trains(tmp_path):
    configs = q_runs() + [tiny(method="eq", rewardless=0.3, seed=0)]
    heard: dict[str, list[int]] = {}
    run_grid(configs, tmp_path, on_progress=lambda name, ep: heard.setdefault(name, []).append(ep))
    assert set(heard) == {c.name for c in configs}
    for config in configs:
        episodes = heard[config.name]
        final = fs.read_logbook(tmp_path / config.name)[-1]["episodes"]
        assert episodes == sorted(episodes) and episodes[-1] == final == config.budget
    # RL-only members at every evaluation point, Evo-RL at every generation
    assert len(heard[configs[0].name]) == configs[0].budget // configs[0].eval_every
    assert len(heard[configs[-1].name]) == configs[-1].budget // configs[-1].generation_cost


def test_a_pooled_grid_hears_of_a_member_while_its_group_trains_on(tmp_path, monkeypatch):
    # groups [0, 2] and [1, 3] in two workers (forked: the patches below reach them); each
    # evaluation takes 0.1 s more, so member 1 trains on for 4-5 evaluations after 3 stops
    _low_threshold(monkeypatch)
    monkeypatch.setattr(parallel, "POLL_SECONDS", 0.05)
    real = lockstep_runs.Progress.on_eval

    def slow(self, point, logbook):
        time.sleep(0.1)
        real(self, point, logbook)

    monkeypatch.setattr(lockstep_runs.Progress, "on_eval", slow)
    configs = q_runs(budget=60, stop_when_solved=True)
    heard = []

    def on_done(name, status):
        heard.append((name, status, fs.is_finished(tmp_path / configs[1].name)))

    done = run_grid(configs, tmp_path, workers=2, on_done=on_done)
    assert set(done.values()) == {"finished"}
    assert sorted(name for name, _, _ in heard) == sorted(c.name for c in configs)  # once each
    assert (configs[3].name, "finished", False) in heard  # heard while its group trained on


def test_a_grid_in_groups_of_one_cell_equals_one_run_after_another(tmp_path):
    configs = q_runs()  # two cells (0% and 30%) of two trials, consecutive in grid order
    assert [[c.name for c in g] for g in lockstep_groups(configs, workers=2, size=2)] == [
        [configs[0].name, configs[1].name], [configs[2].name, configs[3].name]]
    assert [len(g) for g in lockstep_groups(configs, size=3)] == [3, 1]
    run_grid(configs, tmp_path / "alone", lockstep=False)
    done = run_grid(configs, tmp_path / "cells", group_size=2)
    assert set(done.values()) == {"finished"}
    for config in configs:
        same_run(tmp_path / "alone" / config.name, tmp_path / "cells" / config.name)
        assert fs.read_summary(tmp_path / "cells" / config.name)["lockstep_members"] == 2
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="group_size must be a positive integer"):
            run_grid(configs, tmp_path / "bad", group_size=bad)
    assert not (tmp_path / "bad").exists()


def test_a_cell_begun_alone_resumes_inside_a_grid_of_one_cell_groups(tmp_path, monkeypatch):
    # `reproduce --fractions 0.3` stopped part way, then `reproduce --group-size 2` over both
    # shares: the 30% cell's group is the same group, so it resumes from its checkpoint
    configs = q_runs(budget=24)
    run_grid(configs, tmp_path / "alone", lockstep=False)
    real = lockstep_runs.Progress.on_eval
    calls = []

    def stop(self, point, logbook):
        calls.append(point)
        real(self, point, logbook)
        if len(calls) == 6:
            raise KeyboardInterrupt

    monkeypatch.setattr(lockstep_runs.Progress, "on_eval", stop)
    with pytest.raises(KeyboardInterrupt):
        run_grid(configs[2:], tmp_path / "lock")
    ckpt = group_checkpoint(tmp_path / "lock", configs[2:])
    assert ckpt.exists()
    monkeypatch.setattr(lockstep_runs.Progress, "on_eval", real)
    resumed = []

    def load(path, *args, **kwargs):
        resumed.append(path)
        return real_load(path, *args, **kwargs)

    monkeypatch.setattr(rl_lockstep, "load_checkpoint", load)
    done = run_grid(configs, tmp_path / "lock", group_size=2)
    assert set(done.values()) == {"finished"} and resumed == [ckpt]
    for config in configs:
        same_run(tmp_path / "alone" / config.name, tmp_path / "lock" / config.name)


def test_without_its_checkpoint_a_group_starts_over_without_its_finished_members(
        tmp_path, monkeypatch):
    # the folders of a grid moved to another machine: its finished runs, no checkpoint
    _low_threshold(monkeypatch)
    configs = q_runs(budget=60, stop_when_solved=True)
    run_grid(configs, tmp_path / "whole")
    moved = tmp_path / "moved"
    shutil.copytree(tmp_path / "whole" / configs[3].name, moved / configs[3].name)
    done = run_grid(configs, moved)
    assert done[configs[3].name] == "skipped (finished before)"
    for config in configs:
        same_run(tmp_path / "whole" / config.name, moved / config.name)
    assert fs.read_summary(moved / configs[0].name)["lockstep_members"] == 3


def test_groups_share_env_learner_preset_and_budget_and_split_over_workers():
    configs = q_runs() + [tiny(method="dqn", seed=0), tiny(method="q", seed=5, budget=24)]
    groups = lockstep_groups(configs, workers=2)
    assert [[c.name for c in g] for g in groups] == [
        [configs[0].name, configs[2].name], [configs[1].name, configs[3].name],
        [configs[4].name], [configs[5].name]]
    assert group_key(tiny(method="eq")) is None
    assert group_key(tiny(method="q", env_id="FrozenLake-v1")) is None
    assert group_key(tiny(method="q", env_kwargs={"max_episode_steps": 50})) is None
    with pytest.raises(ValueError, match="cannot run in lockstep"):
        lockstep_groups([tiny(method="ea")])
    with pytest.raises(ValueError, match="share env, learner"):
        run_lockstep([tiny(method="q"), tiny(method="dqn")], "unused")
