"""A grid's RL-only runs in lockstep (evorl_deap/experiments/lockstep_runs.py)."""

from __future__ import annotations

import numpy as np
import pytest

from evorl_deap.experiments import folder as fs
from evorl_deap.experiments import lockstep_runs
from evorl_deap.experiments.lockstep_runs import (
    group_checkpoint,
    group_key,
    lockstep_groups,
    run_lockstep,
)
from evorl_deap.experiments.runner import run_grid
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
    monkeypatch.setattr(lockstep_runs.Progress, "on_eval", real)
    done = run_grid(configs, tmp_path / "lock")
    assert set(done.values()) == {"finished"}
    for config in configs:
        same_run(tmp_path / "alone" / config.name, tmp_path / "lock" / config.name)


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
