"""An in-memory individual saved to a folder and read back (evorl_deap/experiments/agent.py)."""

from __future__ import annotations

import numpy as np
import pytest

from evorl_deap import make_toolbox
from evorl_deap.cli import main
from evorl_deap.envs import make_env
from evorl_deap.evolution.toolbox import evolve
from evorl_deap.experiments import Agent, FolderError, load_policy
from evorl_deap.experiments import folder as fs
from evorl_deap.learners import QLearner

SMALL = dict(population_size=4, infancy_episodes=2, eval_episodes=3)


@pytest.fixture(scope="module")
def evolved():
    made = {}

    def get(learner="q"):
        if learner not in made:
            tb = make_toolbox("CartPole-v0", learner=learner, seed=2, **SMALL)
            _, _, hof = evolve(tb, ngen=1, verbose=False)
            tb.close()
            made[learner] = (hof[0], tb)
        return made[learner]

    return get


def observations(n=30):
    env = make_env("CartPole-v0")
    obs, _ = env.reset(seed=3)
    out = [obs]
    for t in range(n - 1):
        obs, _, terminated, truncated, _ = env.step(t % 2)
        if terminated or truncated:
            obs, _ = env.reset()
        out.append(obs)
    env.close()
    return np.stack(out)


@pytest.mark.parametrize("learner", ["q", "dqn", None], ids=["eq", "edqn", "ea"])
def test_save_and_load_give_the_same_agent(evolved, tmp_path, learner):
    best, tb = evolved(learner)
    agent = Agent.from_individual(best, tb)
    agent.save(tmp_path / "agent")
    loaded = Agent.load(tmp_path / "agent")
    assert loaded.tree == str(best) and loaded.fitness == best.fitness.values[0]
    obs = observations()
    np.testing.assert_array_equal(loaded.predict(obs)[0], agent.predict(obs)[0])
    np.testing.assert_array_equal(load_policy(tmp_path / "agent").predict(obs)[0],
                                  agent.predict(obs)[0])
    assert (tmp_path / "agent" / fs.TREE_PNG).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if learner is None:
        assert loaded.learner is None and not (tmp_path / "agent" / fs.LEARNED).exists()
    else:
        for key in best.learned:
            np.testing.assert_array_equal(loaded.learned[key], best.learned[key])


def test_show_reads_a_saved_agent(evolved, tmp_path, capsys):
    best, tb = evolved()
    Agent.from_individual(best, tb).save(tmp_path / "agent")
    assert main(["show", str(tmp_path / "agent"), "--episodes", "1"]) == 0
    out = capsys.readouterr().out
    assert f"best instinct: {best}" in out and "roll-out returns:" in out


def test_evaluate_policy_runs_on_a_loaded_agent(evolved, tmp_path):
    evaluation = pytest.importorskip("stable_baselines3.common.evaluation")
    best, tb = evolved()
    Agent.from_individual(best, tb).save(tmp_path / "agent")
    mean, std = evaluation.evaluate_policy(Agent.load(tmp_path / "agent"),
                                           make_env("CartPole-v0"), n_eval_episodes=2,
                                           warn=False)
    assert mean >= 1.0 and std >= 0.0


def test_saving_again_replaces_the_files(evolved, tmp_path):
    q_best, q_tb = evolved("q")
    ea_best, ea_tb = evolved(None)
    Agent.from_individual(q_best, q_tb).save(tmp_path / "agent")
    Agent.from_individual(ea_best, ea_tb).save(tmp_path / "agent")
    loaded = Agent.load(tmp_path / "agent")
    assert loaded.tree == str(ea_best) and loaded.learner is None


def test_a_folder_holding_something_else_is_refused(evolved, tmp_path):
    best, tb = evolved()
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(FolderError, match="not empty and holds no run or agent"):
        Agent.from_individual(best, tb).save(tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


@pytest.mark.parametrize("kwargs, match", [
    (dict(pset_kwargs={"ranges": [(-1, 1)] * 4}), "pset differs"),
    (dict(learner=QLearner(learning_rate=0.5)), "learner .* differs"),
])
def test_settings_a_folder_cannot_rebuild_are_refused(evolved, kwargs, match):
    best, _ = evolved()
    tb = make_toolbox("CartPole-v0", seed=2, **{**SMALL, **kwargs})
    tb.close()
    with pytest.raises(ValueError, match=match):
        Agent.from_individual(best, tb)
