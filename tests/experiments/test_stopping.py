"""Runs that end when solved, as the paper's experiments did (RunConfig.stop_when_solved)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from evorl_deap.experiments import folder as fs
from evorl_deap.experiments.lockstep_runs import group_key
from evorl_deap.experiments.results import load_runs, pool
from evorl_deap.experiments.runner import run_one
from evorl_deap.experiments.spec import RunConfig, expand_grid, load_grid

from .conftest import tiny

THRESHOLD = 0.7  # FrozenLake-v1's reward threshold
#: Runs on the non-slippery lake that reach the threshold part way through their budget.
SOLVING = {
    "eq": dict(method="eq", seed=2, budget=800, population_size=10, infancy_episodes=10),
    "q": dict(method="q", seed=0, budget=400, population_size=6, infancy_episodes=5),
}


def lake(stop: bool, **kwargs) -> RunConfig:
    return RunConfig(env_id="FrozenLake-v1", env_kwargs={"is_slippery": False}, rewardless=0.0,
                     eval_episodes=3, stop_when_solved=stop, preset="lineage", **kwargs)


@pytest.mark.parametrize("method", sorted(SOLVING))
def test_a_run_ends_at_its_first_solved_evaluation_and_is_the_full_runs_prefix(method,
                                                                              tmp_path):
    full, stop = lake(False, **SOLVING[method]), lake(True, **SOLVING[method])
    for config in (full, stop):
        run_one(config, tmp_path / config.name, progress=False)
    rows_full = fs.read_logbook(tmp_path / full.name)
    rows_stop = fs.read_logbook(tmp_path / stop.name)
    solved = [i for i, r in enumerate(rows_full) if r["fitness_max"] >= THRESHOLD]
    assert solved and solved[0] < len(rows_full) - 1  # the full run goes on after solving
    assert rows_stop == rows_full[:solved[0] + 1]
    summary = fs.read_summary(tmp_path / stop.name)
    assert summary["final_best"] == rows_stop[-1]["fitness_max"] >= THRESHOLD
    assert summary["episodes"] == rows_stop[-1]["episodes"] < stop.budget


def test_a_run_that_never_solves_trains_its_whole_budget(tmp_path):
    config = tiny(stop_when_solved=True)  # CartPole-v0: 12 episodes never reach 195
    run_one(config, tmp_path / config.name, progress=False)
    assert fs.read_summary(tmp_path / config.name)["episodes"] == config.budget


def test_the_flag_names_the_folder_round_trips_and_old_configs_read_as_full_budget():
    stop = RunConfig(stop_when_solved=True)
    assert stop.name == RunConfig().name + "-stop"
    assert RunConfig.from_dict(stop.to_dict()) == stop
    old = RunConfig().to_dict()
    del old["stop_when_solved"]
    assert RunConfig.from_dict(old).stop_when_solved is False
    with pytest.raises(ValueError, match="stop_when_solved must be true or false; got 1"):
        RunConfig(stop_when_solved=1)


def test_the_papers_grid_stops_and_full_budget_overrides():
    assert load_grid()["stop_when_solved"] is True
    assert all(c.stop_when_solved for c in expand_grid(envs=["CartPole-v0"], trials=1))
    assert not any(c.stop_when_solved
                   for c in expand_grid(envs=["CartPole-v0"], trials=1, stop_when_solved=False))
    spec = {k: v for k, v in load_grid().items() if k != "stop_when_solved"}
    assert not any(c.stop_when_solved for c in expand_grid(spec, envs=["CartPole-v0"], trials=1))


def test_lockstep_groups_keep_the_two_rules_apart():
    assert group_key(tiny(method="q")) != group_key(tiny(method="q", stop_when_solved=True))


def test_reports_refuse_to_pool_the_two_rules_and_a_stopped_run_holds_its_value(tmp_path):
    configs = [lake(True, **SOLVING["q"]), lake(True, **{**SOLVING["q"], "seed": 1})]
    for config in configs:
        run_one(config, tmp_path / "stop" / config.name, progress=False)
    cell = next(iter(pool(load_runs([tmp_path / "stop"])).values()))
    lengths = sorted(len(r.rows) for r in cell.runs)
    assert lengths[0] < lengths[1]  # one run stopped before the other
    episodes, mean, _ = cell.curve()
    assert len(episodes) == lengths[-1]
    short = min(cell.runs, key=lambda r: len(r.rows))
    long = max(cell.runs, key=lambda r: len(r.rows))
    tail = [r["fitness_max"] for r in long.rows[len(short.rows):]]
    held = short.rows[-1]["fitness_max"]
    assert np.allclose(mean[len(short.rows):], (np.array(tail) + held) / 2)
    full = dataclasses.replace(configs[0], stop_when_solved=False)
    run_one(full, tmp_path / "full" / full.name, progress=False)
    with pytest.raises(ValueError, match="2 runs stop when solved and 1 train their whole "
                                         "budget; report the two kinds separately"):
        pool(load_runs([tmp_path / "stop", tmp_path / "full"]))
