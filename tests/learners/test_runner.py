import gymnasium as gym
import numpy as np
import pytest

from evorl_deap.envs.binning import make_binning
from evorl_deap.learners import EpisodeStats, QLearner, run_episode, train

from .helpers import AngleInstinct, ChainEnv, RecordingLearner, RewardlessCells, StepsInstinct


def test_semi_mdp_transition_spans_instinct_steps():
    # Learner acts at t=0, instinct claims t=1,2, learner acts at t=3, instinct t=4 to the end.
    env = ChainEnv([1.0, 2.0, 4.0, 8.0, 16.0, 32.0])
    rec = RecordingLearner()  # gamma 0.5
    stats = run_episode(env, rec, StepsInstinct([1, 2, 4, 5]))
    assert rec.acted == [0.0, 3.0]
    g = 0.5
    assert rec.observed == [
        (0.0, 0, 1.0 + g * 2.0 + g**2 * 4.0, 3.0, g**3, False, True),
        (3.0, 0, 8.0 + g * 16.0 + g**2 * 32.0, 6.0, g**3, True, True),
    ]
    assert stats == EpisodeStats(63.0, 63.0, 6, 4, 2, 0)
    assert rec.episodes == 1


def test_truncation_bootstraps_and_is_not_terminal():
    env = ChainEnv([1.0, 1.0], terminate=False)
    rec = RecordingLearner()
    run_episode(env, rec)
    assert rec.observed[-1][5] is False and rec.observed[-1][4] == 0.5


def test_feedback_false_when_any_spanned_step_is_rewardless():
    # State 2 (reached by the step from t=1, an instinct step) is rewardless.
    env = ChainEnv([1.0, 2.0, 4.0, 8.0], rewardless=[2])
    rec = RecordingLearner()
    stats = run_episode(env, rec, StepsInstinct([1]))
    # transition 0 -> 2 spans step 1 which landed in state 2: no feedback, reward 0 there
    assert rec.observed[0] == (0.0, 0, 1.0 + 0.5 * 0.0, 2.0, 0.25, False, False)
    assert rec.observed[1][6] is True and rec.observed[2][6] is True
    assert stats.true_return == 15.0 and stats.reward_return == 13.0
    assert stats.rewardless_steps == 1


def test_learner_never_asked_or_updated_in_claimed_states():
    env = gym.make("CartPole-v1")
    binning = make_binning(env.observation_space, env_id="CartPole-v1")
    agent = QLearner().build(env.observation_space, env.action_space, seed=1, binning=binning)
    instinct = AngleInstinct(0.02)
    asked = []
    original = agent.act

    def spy(obs, explore=True):  # test-only spy, never pickled
        asked.append(np.array(obs))
        return original(obs, explore)

    agent.act = spy
    all_stats = [run_episode(env, agent, instinct, seed=s) for s in range(20)]
    asked = np.array(asked)
    assert len(asked) == sum(s.learner_steps for s in all_stats)
    assert sum(s.instinct_steps for s in all_stats) > 0
    assert not np.any(asked[:, 2] > 0.02)
    # updated entries are exactly the cells the learner acted in (claimed-only cells untouched)
    visited = np.flatnonzero(agent.get_state()["visits"].sum(axis=1))
    assert set(visited) <= set(binning.index_batch(asked).tolist())


def test_claimed_only_cells_keep_initial_values():
    env = ChainEnv([1.0] * 5)
    cfg = QLearner(q_init=-3.0, bins=5, ranges=((0.0, 5.0),))
    agent = cfg.build(env.observation_space, env.action_space, seed=0)
    run_episode(env, agent, StepsInstinct([1, 2, 4]))
    q = agent.get_state()["q"]
    assert np.all(q[[1, 2, 4]] == -3.0)
    assert agent.get_state()["visits"][[1, 2, 4]].sum() == 0
    assert agent.get_state()["visits"].sum() == 2  # transitions 0->3 and 3->end


def test_ea_only_mode_uses_default_action():
    env = ChainEnv([1.0] * 4)
    seen = []

    class Env(ChainEnv):
        def step(self, action):
            seen.append(action)
            return super().step(action)

    stats = run_episode(Env([1.0] * 4), None, StepsInstinct([2], action=0), default_action=1)
    assert seen == [1, 1, 0, 1]
    assert stats.instinct_steps == 1 and stats.learner_steps == 3
    with pytest.raises(TypeError, match="default_action"):
        run_episode(env, None, default_action=1.5)


def test_learn_false_leaves_learner_untouched():
    env = ChainEnv([1.0] * 3)
    rec = RecordingLearner()
    run_episode(env, rec, explore=False, learn=False)
    assert rec.observed == [] and rec.episodes == 0 and len(rec.acted) == 3


def test_train_counts_episodes_and_finishes():
    rec = RecordingLearner()
    out = train(ChainEnv([1.0] * 3), rec, 4)
    assert len(out) == 4 and rec.episodes == 4 and rec.finished == 1
    with pytest.raises(ValueError, match="episodes"):
        train(ChainEnv([1.0]), rec, -1)


def test_rewardless_wrapper_feedback_reaches_learner():
    env0 = gym.make("CartPole-v1")
    binning = make_binning(env0.observation_space, env_id="CartPole-v1")
    env = RewardlessCells(env0, binning, 0.3, seed=0)
    skip = QLearner().build(env.observation_space, env.action_space, seed=0, binning=binning)
    zero = QLearner(rewardless="zero").build(
        env.observation_space, env.action_space, seed=0, binning=binning
    )
    s_skip = train(env, skip, 5, seed=0)
    s_zero = train(env, zero, 5, seed=0)
    n_skip = skip.get_state()["visits"].sum()
    steps_skip = sum(s.learner_steps for s in s_skip)
    rl = sum(s.rewardless_steps for s in s_skip)
    assert rl > 0
    assert n_skip < steps_skip  # skipped transitions are not counted
    assert zero.get_state()["visits"].sum() == sum(s.learner_steps for s in s_zero)
