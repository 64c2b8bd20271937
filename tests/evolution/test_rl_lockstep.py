"""RL-only runs in lockstep (evorl_deap/evolution/rl_lockstep.py): each run as if alone."""

from __future__ import annotations

import numpy as np
import pytest

from evorl_deap.evolution import CheckpointError
from evorl_deap.evolution.baselines import rl_only
from evorl_deap.evolution.rl_lockstep import rl_only_lockstep

RUNS = [(0.3, 0), (0.0, 1), (0.5, 2)]
ROW_KEYS = ("gen", "nevals", "episodes", "steps", "eval_steps")


def rows(logbook):
    return [{k: r[k] for k in ROW_KEYS} for r in logbook]


def fitness(logbook):
    return [r["max"] for r in logbook.chapters["fitness"]]


def max_state_diff(a, b) -> float:
    assert set(a) == set(b)
    return max(float(np.max(np.abs(np.asarray(a[k], float) - np.asarray(b[k], float))))
               if np.asarray(a[k]).size else 0.0 for k in a)


@pytest.mark.parametrize("env_id, budget", [("CartPole-v0", 40), ("Acrobot-v1", 12),
                                            ("MountainCar-v0", 12)])
def test_tabular_runs_equal_rl_only_alone_bit_for_bit(env_id, budget):
    group = rl_only_lockstep(env_id, "q", RUNS, budget, eval_every=5, eval_episodes=4)
    for (share, seed), (state, log) in zip(RUNS, group):
        ref_state, ref_log = rl_only(env_id, "q", budget, share, seed, eval_every=5,
                                     eval_episodes=4)
        assert rows(log) == rows(ref_log)
        assert fitness(log) == fitness(ref_log)
        assert max_state_diff(state, ref_state) == 0.0


@pytest.mark.parametrize("learner, budget", [("dqn", 12), ("ppo", 16)])
def test_a_network_run_does_not_depend_on_the_other_members(learner, budget):
    group = rl_only_lockstep("CartPole-v0", learner, RUNS, budget, eval_every=4,
                             eval_episodes=3)
    for run, (state, log) in zip(RUNS, group):
        ((alone_state, alone_log),) = rl_only_lockstep("CartPole-v0", learner, [run], budget,
                                                       eval_every=4, eval_episodes=3)
        assert rows(log) == rows(alone_log) and fitness(log) == fitness(alone_log)
        assert max_state_diff(state, alone_state) == 0.0


@pytest.mark.parametrize("learner", ["dqn", "ppo"])
def test_a_network_run_agrees_with_the_per_step_rl_only_to_float_rounding(learner):
    (share, seed), budget = RUNS[0], 4
    ((state, log),) = rl_only_lockstep("CartPole-v0", learner, [RUNS[0]], budget,
                                       eval_every=4, eval_episodes=3)
    ref_state, ref_log = rl_only("CartPole-v0", learner, budget, share, seed, eval_every=4,
                                 eval_episodes=3)
    assert rows(log) == rows(ref_log)
    assert fitness(log) == pytest.approx(fitness(ref_log), abs=1e-9)
    assert max_state_diff(state, ref_state) < 1e-4


def test_a_solved_member_stops_and_the_others_go_on(monkeypatch):
    budget = 30
    group = rl_only_lockstep("CartPole-v0", "q", RUNS, budget, eval_every=5, eval_episodes=3,
                             stop_when_solved=True)
    for (share, seed), (_, log) in zip(RUNS, group):
        _, ref = rl_only("CartPole-v0", "q", budget, share, seed, eval_every=5,
                         eval_episodes=3, stop_when_solved=True)
        assert fitness(log) == fitness(ref)


def test_an_interrupted_group_resumes_to_the_same_result(tmp_path):
    kw = dict(eval_every=4, eval_episodes=3)
    expected = rl_only_lockstep("CartPole-v0", "dqn", RUNS[:2], 16, **kw)
    path = tmp_path / "group.pkl"
    seen = []

    def stop(member, point, logbook):
        seen.append(point)
        if point == 1 and member == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        rl_only_lockstep("CartPole-v0", "dqn", RUNS[:2], 16, checkpoint=path, on_eval=stop,
                         **kw)
    resumed = rl_only_lockstep("CartPole-v0", "dqn", RUNS[:2], 16, checkpoint=path,
                               resume=True, **kw)
    for (s, log), (rs, rlog) in zip(expected, resumed):
        assert rows(log) == rows(rlog) and fitness(log) == fitness(rlog)
        assert max_state_diff(s, rs) == 0.0
    with pytest.raises(CheckpointError):
        rl_only_lockstep("CartPole-v0", "dqn", RUNS[:2], 20, checkpoint=path, resume=True,
                         **kw)


@pytest.mark.parametrize("kwargs, message", [
    ({"runs": []}, "at least one"),
    ({"runs": [(0.3, 0), (0.3, 0)]}, "distinct"),
    ({"runs": [(1.5, 0)]}, r"rewardless must be in \[0, 1\]"),
    ({"runs": [0.3]}, "pairs"),
    ({"runs": [(0.3, 1.5)]}, "seed must be an integer"),
    ({"budget": 0}, "budget must be an integer >= 1"),
    ({"eval_every": 0}, "eval_every"),
    ({"env_id": "FrozenLake-v1"}, "to run in lockstep"),
    ({"resume": True}, "needs a checkpoint"),
])
def test_bad_arguments_are_one_clear_error(kwargs, message):
    args = {"env_id": "CartPole-v0", "learner": "q", "runs": RUNS, "budget": 4, **kwargs}
    with pytest.raises(ValueError, match=message):
        rl_only_lockstep(**args)
