"""RL-only runs in lockstep (evorl_deap/evolution/rl_lockstep.py): each run as if alone.

The reference is the per-step definition of an RL-only run, written here: one learner
(``config.build``) trained by ``run_episode`` on one ``make_env`` seeded once, scored every
``eval_every`` episodes by the public ``maturity``.
"""

from __future__ import annotations

import numpy as np
import pytest

from evorl_deap.envs import make_env
from evorl_deap.evolution import CheckpointError, SilentInstinct, maturity
from evorl_deap.evolution.baselines import rl_only
from evorl_deap.evolution.rl_lockstep import rl_only_lockstep
from evorl_deap.evolution.seeding import derive_seed
from evorl_deap.evolution.toolbox import resolve_learner
from evorl_deap.learners import run_episode

RUNS = [(0.3, 0), (0.0, 1), (0.5, 2)]
ROW_KEYS = ("gen", "nevals", "episodes", "steps", "eval_steps")


def reference(env_id, learner, budget, share, seed, eval_every, eval_episodes, stop=None,
              **env_kwargs):
    """``(learned state, greedy returns, episodes, training steps)`` of one run, step by step."""
    config = resolve_learner(learner, None, None)
    env = make_env(env_id, share, seed=derive_seed(seed, 0), mask_seed=seed, **env_kwargs)
    live = config.build(env.observation_space, env.action_space, seed=derive_seed(seed, 1),
                        binning=env.binning, env_id=env_id)
    fits, episodes, steps = [], [], 0
    done = 0
    while done < budget and not (stop is not None and fits and fits[-1] >= stop):
        for _ in range(min(eval_every, budget - done)):
            first = done == 0
            stats = run_episode(env, live, None, seed=derive_seed(seed, 2) if first else None)
            steps += stats.steps
            done += 1
        if done >= budget:
            live.finish()
        returns, _, _ = maturity(SilentInstinct(), live, env_id, eval_episodes,
                                 derive_seed(seed, 3, len(fits)), **env_kwargs)
        fits.append(float(returns.mean()))
        episodes.append(done)
    env.close()
    return live.get_state(), fits, episodes, steps


def same_as_reference(env_id, learner, budget, run, result, *, eval_every, eval_episodes,
                      stop=None, atol=0.0, **env_kwargs):
    state, log = result
    ref_state, ref_fits, ref_episodes, ref_steps = reference(
        env_id, learner, budget, *run, eval_every, eval_episodes, stop, **env_kwargs)
    assert [r["episodes"] for r in log] == ref_episodes
    assert log[-1]["steps"] == ref_steps
    assert fitness(log) == pytest.approx(ref_fits, abs=atol)
    assert max_state_diff(state, ref_state) <= atol


def rows(logbook):
    return [{k: r[k] for k in ROW_KEYS} for r in logbook]


def fitness(logbook):
    return [r["max"] for r in logbook.chapters["fitness"]]


def max_state_diff(a, b) -> float:
    assert set(a) == set(b)
    return max(float(np.max(np.abs(np.asarray(a[k], float) - np.asarray(b[k], float))))
               if np.asarray(a[k]).size else 0.0 for k in a)


@pytest.mark.parametrize("env_id, budget, env_kwargs", [
    ("CartPole-v0", 40, {}), ("Acrobot-v1", 12, {}), ("MountainCar-v0", 12, {}),
    ("FrozenLake-v1", 40, {}), ("CartPole-v0", 20, {"max_episode_steps": 30})])
def test_tabular_runs_equal_the_per_step_definition_bit_for_bit(env_id, budget, env_kwargs):
    group = rl_only_lockstep(env_id, "q", RUNS, budget, eval_every=5, eval_episodes=4,
                             env_kwargs=env_kwargs)
    for run, result in zip(RUNS, group):
        same_as_reference(env_id, "q", budget, run, result, eval_every=5, eval_episodes=4,
                          **env_kwargs)


def test_rl_only_is_a_lockstep_of_one():
    state, log = rl_only("CartPole-v0", "q", 20, 0.3, 2, eval_every=5, eval_episodes=4)
    ((g_state, g_log),) = rl_only_lockstep("CartPole-v0", "q", [(0.3, 2)], 20, eval_every=5,
                                           eval_episodes=4)
    assert rows(log) == rows(g_log) and max_state_diff(state, g_state) == 0.0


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
def test_a_network_run_agrees_with_the_per_step_definition_to_float_rounding(learner):
    result = rl_only_lockstep("CartPole-v0", learner, [RUNS[0]], 4, eval_every=4,
                              eval_episodes=3)[0]
    same_as_reference("CartPole-v0", learner, 4, RUNS[0], result, eval_every=4,
                      eval_episodes=3, atol=1e-4)


def test_a_solved_member_stops_and_the_others_go_on():
    budget, kw = 300, {"is_slippery": False}  # FrozenLake-v1's threshold: 0.70
    runs = [(0.0, 0), (0.0, 1), (0.0, 2), (0.0, 3)]
    group = rl_only_lockstep("FrozenLake-v1", "q", runs, budget, eval_every=10,
                             eval_episodes=3, stop_when_solved=True, env_kwargs=kw)
    ended = [log[-1]["episodes"] for _, log in group]
    assert min(ended) < budget  # someone solved early and stopped there
    for run, result in zip(runs, group):
        same_as_reference("FrozenLake-v1", "q", budget, run, result, eval_every=10,
                          eval_episodes=3, stop=0.7, **kw)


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


def test_checkpointed_spans_change_no_result_and_report_each_point_once(tmp_path):
    """Members wait for each other only at checkpoints (here every 3 of 7 points): the
    logbooks and states are those of a group that never waits; ``on_eval`` hears of every
    member's every point once, in order, with the logbook up to it, a span's last point
    after the span's checkpoint and the others as they happen."""
    kw = dict(eval_every=2, eval_episodes=3)
    expected = rl_only_lockstep("CartPole-v0", "dqn", RUNS, 14, **kw)
    path = tmp_path / "group.pkl"
    seen = []

    def record(member, point, logbook):
        seen.append((member, point, logbook[-1]["gen"], path.exists()))

    got = rl_only_lockstep("CartPole-v0", "dqn", RUNS, 14, checkpoint=path, checkpoint_every=3,
                           on_eval=record, **kw)
    for (s, log), (gs, glog) in zip(expected, got):
        assert rows(log) == rows(glog) and fitness(log) == fitness(glog)
        assert max_state_diff(s, gs) == 0.0
    for m in range(len(RUNS)):
        assert [p for member, p, _, _ in seen if member == m] == list(range(7))
    assert all(gen == p for _, p, gen, _ in seen)
    assert all(saved for _, p, _, saved in seen if p in (2, 5, 6))
    assert not any(saved for _, p, _, saved in seen if p in (0, 1))


@pytest.mark.parametrize("kwargs, message", [
    ({"runs": []}, "at least one"),
    ({"runs": [(0.3, 0), (0.3, 0)]}, "distinct"),
    ({"runs": [(1.5, 0)]}, r"rewardless must be in \[0, 1\]"),
    ({"runs": [0.3]}, "pairs"),
    ({"runs": [(0.3, 1.5)]}, "seed must be an integer"),
    ({"budget": 0}, "budget must be an integer >= 1"),
    ({"eval_every": 0}, "eval_every"),
    ({"learner": None}, "needs a learner"),
    ({"resume": True}, "needs a checkpoint"),
])
def test_bad_arguments_are_one_clear_error(kwargs, message):
    args = {"env_id": "CartPole-v0", "learner": "q", "runs": RUNS, "budget": 4, **kwargs}
    with pytest.raises(ValueError, match=message):
        rl_only_lockstep(**args)


def test_on_finish_reports_each_member_once_with_its_final_state(tmp_path):
    seen = []
    group = rl_only_lockstep("CartPole-v0", "q", RUNS, 12, eval_every=4, eval_episodes=2,
                             checkpoint=tmp_path / "g.pkl",
                             on_finish=lambda m, state, log: seen.append((m, state, len(log))))
    assert sorted(m for m, _, _ in seen) == [0, 1, 2]
    for m, state, n in seen:
        assert max_state_diff(state, group[m][0]) == 0.0 and n == len(group[m][1]) == 3
    # a group resumed from a checkpoint that holds every member stopped reports them again
    again = []
    rl_only_lockstep("CartPole-v0", "q", RUNS, 12, eval_every=4, eval_episodes=2,
                     checkpoint=tmp_path / "g.pkl", resume=True,
                     on_finish=lambda m, state, log: again.append(m))
    assert sorted(again) == [0, 1, 2]
    with pytest.raises(TypeError, match="on_finish must be callable"):
        rl_only_lockstep("CartPole-v0", "q", RUNS, 12, on_finish=3)
