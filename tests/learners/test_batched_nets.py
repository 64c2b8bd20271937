import pickle

import numpy as np
import pytest
from gymnasium import spaces

from evorl_deap.learners import DQNLearner
from evorl_deap.learners.batched_nets import StackedDQN

OBS = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
ACT = spaces.Discrete(2)
SMALL = dict(hidden=(16, 8), batch_size=8, learning_starts=5, target_update_interval=7,
             buffer_size=40)


def close_states(a, b, rtol=2e-4, atol=2e-5):
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=rtol, atol=atol, err_msg=k)


@pytest.mark.parametrize("schedule, rewardless", [("age", "skip"), ("steps", "zero"),
                                                  ("constant", "skip")])
def test_stacked_members_follow_separate_agents(schedule, rewardless):
    """Interleaved acts, transitions (with gradient steps, target syncs and a full FIFO
    buffer) and episode ends: member i follows agent i to float rounding."""
    cfg = DQNLearner(epsilon_schedule=schedule, rewardless=rewardless, epsilon_decay_steps=50,
                     epsilon_decay_episodes=5.0, **SMALL)
    n = 3
    seeds = [10, 11, 12]
    agents = [cfg.build(OBS, ACT, seed=s) for s in seeds]
    inherited = agents[2].get_state()
    inherited = {k: v + 0.1 if k != "age" else np.array(3.0) for k, v in inherited.items()}
    agents[2].set_state(inherited)
    stacked = StackedDQN.build(cfg, OBS, ACT, [None, None, inherited], seeds)
    rng = np.random.default_rng(0)
    for step in range(100):
        members = np.flatnonzero(rng.random(n) < 0.8)
        if members.size == 0:
            continue
        obs = rng.uniform(-1, 1, (members.size, 3)).astype(np.float32)
        # Greedy actions are compared only where the Q-values are clearly apart (rounding).
        q = stacked.q_values(members, obs).numpy()
        clear = np.abs(q[:, 0] - q[:, 1]) > 1e-3
        got = stacked.act(members, obs, explore=True)
        want = np.array([agents[m].act(o, True) for m, o in zip(members.tolist(), obs)])
        assert (got == want)[clear].all()
        actions = want
        nxt = rng.uniform(-1, 1, (members.size, 3)).astype(np.float32)
        rew = rng.normal(size=members.size).astype(np.float32)
        disc = rng.uniform(0.5, 1, members.size).astype(np.float32)
        term = rng.random(members.size) < 0.2
        fb = rng.random(members.size) < 0.7
        stacked.observe(members, obs, actions, rew, nxt, disc, term, fb)
        for j, m in enumerate(members.tolist()):
            agents[m].observe(obs[j], int(actions[j]), float(rew[j]), nxt[j], float(disc[j]),
                              bool(term[j]), bool(fb[j]))
        if step % 20 == 19:
            stacked.end_episode(members)
            for m in members.tolist():
                agents[m].end_episode()
        for m in range(n):
            assert stacked.epsilon[m] == agents[m].epsilon
    assert (stacked.size == [a.stored for a in agents]).all()
    assert (stacked.size == cfg.buffer_size).any()  # the FIFO wrapped around
    for m in range(n):
        close_states(stacked.state(m), agents[m].get_state())
        assert float(stacked.state(m)["age"]) == agents[m].age
        # The target network follows the online one at the agent's sync points.
        np.testing.assert_allclose(stacked.target[m].numpy(), agents[m].stack.target[0].numpy(),
                                   rtol=2e-4, atol=2e-5)


def test_fresh_members_equal_fresh_agents_exactly():
    cfg = DQNLearner(**SMALL)
    stacked = StackedDQN.build(cfg, OBS, ACT, [None, None], [4, 5])
    for m, s in enumerate((4, 5)):
        want = cfg.build(OBS, ACT, seed=s).get_state()
        got = stacked.state(m)
        for k in want:
            assert np.array_equal(got[k], want[k]), k


def test_training_moves_only_members_that_train():
    cfg = DQNLearner(**SMALL)
    stacked = StackedDQN.build(cfg, OBS, ACT, [None, None], [0, 1])
    before = stacked.state(1)
    rng = np.random.default_rng(1)
    for _ in range(20):
        m = np.array([0])
        o = rng.uniform(-1, 1, (1, 3)).astype(np.float32)
        stacked.observe(m, o, np.array([1]), np.ones(1, np.float32), o, np.ones(1, np.float32),
                        np.zeros(1, bool), np.ones(1, bool))
    after = stacked.state(1)
    for k in before:
        assert np.array_equal(before[k], after[k])
    assert not np.array_equal(stacked.state(0)["q_net.0.weight"], before["q_net.0.weight"])


def test_state_round_trip_and_pickle():
    cfg = DQNLearner(**SMALL)
    stacked = StackedDQN.build(cfg, OBS, ACT, [None], [0])
    state = stacked.state(0)
    again = StackedDQN.build(cfg, OBS, ACT, [state], [0])
    for k in state:
        assert np.array_equal(again.state(0)[k], state[k])
    back = pickle.loads(pickle.dumps(stacked))
    assert np.array_equal(back.flat.numpy(), stacked.flat.numpy())


def test_bad_input():
    with pytest.raises(TypeError, match="config"):
        StackedDQN.build("dqn", OBS, ACT, [None], [0])
    with pytest.raises(ValueError, match="seeds"):
        StackedDQN.build(DQNLearner(**SMALL), OBS, ACT, [None, None], [0])
    with pytest.raises(ValueError, match="state keys"):
        StackedDQN.build(DQNLearner(**SMALL), OBS, ACT,
                         [{"q_net.0.weight": np.zeros((2, 2))}], [0])
