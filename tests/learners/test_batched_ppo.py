import pickle

import numpy as np
import pytest
from gymnasium import spaces

from evorl_deap.learners import PPOLearner
from evorl_deap.learners.batched_ppo import StackedPPO

from .helpers import mlp_outputs

OBS = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
ACT = spaces.Discrete(3)
SMALL = dict(hidden=(16, 8), n_steps=12, batch_size=5, n_epochs=3)


def close_states(a, b, rtol=2e-4, atol=2e-5):
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=rtol, atol=atol, err_msg=k)


def transitions(rng, k):
    obs = rng.uniform(-1, 1, (k, 3)).astype(np.float32)
    nxt = rng.uniform(-1, 1, (k, 3)).astype(np.float32)
    rew = rng.normal(size=k)
    disc = rng.uniform(0.5, 1, k)
    term = rng.random(k) < 0.2
    fb = rng.random(k) < 0.7
    return obs, nxt, rew, disc, term, fb


@pytest.mark.parametrize("rewardless, entropy, anneal", [
    ("skip", "constant", None),
    ("zero", "age", 150),
    ("skip", "age", None),
])
def test_stacked_members_follow_separate_agents(rewardless, entropy, anneal):
    """Interleaved acts, transitions (updates alone and in groups, skipped transitions that
    break chains), episode ends and the final finish: member i follows agent i."""
    cfg = PPOLearner(rewardless=rewardless, entropy_schedule=entropy, ent_coef=0.01,
                     ent_decay_episodes=6.0, anneal_steps=anneal, **SMALL)
    n = 4
    seeds = [10, 11, 12, 13]
    agents = [cfg.build(OBS, ACT, seed=s) for s in seeds]
    inherited = agents[2].get_state()
    inherited = {k: v + 0.1 if k != "age" else np.array(3.0) for k, v in inherited.items()}
    agents[2].set_state(inherited)
    stacked = StackedPPO.build(cfg, OBS, ACT, [None, None, inherited, None], seeds)
    rng = np.random.default_rng(0)
    for step in range(160):
        members = np.flatnonzero(rng.random(n) < 0.8)
        if members.size == 0:
            continue
        obs, nxt, rew, disc, term, fb = transitions(rng, members.size)
        got = stacked.act(members, obs, explore=True)
        want = np.array([agents[m].act(o, True) for m, o in zip(members.tolist(), obs)])
        assert (got == want).all()
        stacked.observe(members, obs, got, rew, nxt, disc, term, fb)
        for j, m in enumerate(members.tolist()):
            agents[m].observe(obs[j], int(got[j]), float(rew[j]), nxt[j], float(disc[j]),
                              bool(term[j]), bool(fb[j]))
        if step % 17 == 16:
            stacked.end_episode(members)
            for m in members.tolist():
                agents[m].end_episode()
        assert stacked.size.tolist() == [a.buffered for a in agents]
    assert stacked.updates.tolist() == [a.updates for a in agents]
    assert min(stacked.updates) >= 3
    stacked.finish(np.arange(n))
    for a in agents:
        a.finish()
    assert stacked.updates.tolist() == [a.updates for a in agents]
    assert not stacked.size.any()
    for m in range(n):
        close_states(stacked.state(m), agents[m].get_state())
        assert float(stacked.state(m)["age"]) == agents[m].age


def test_members_updating_together_equal_members_updating_alone():
    cfg = PPOLearner(**SMALL)
    together = StackedPPO.build(cfg, OBS, ACT, [None, None], [3, 4])
    alone = [StackedPPO.build(cfg, OBS, ACT, [None], [s]) for s in (3, 4)]
    rng = np.random.default_rng(2)
    both = np.arange(2)
    for _ in range(cfg.n_steps):
        obs, nxt, rew, disc, term, _ = transitions(rng, 2)
        fb = np.ones(2, dtype=bool)
        actions = together.act(both, obs)
        together.observe(both, obs, actions, rew, nxt, disc, term, fb)
        for m in range(2):
            sl = slice(m, m + 1)
            assert alone[m].act(np.array([0]), obs[sl])[0] == actions[m]
            alone[m].observe(np.array([0]), obs[sl], actions[sl], rew[sl], nxt[sl], disc[sl],
                             term[sl], fb[sl])
    assert together.updates.tolist() == [1, 1]
    for m in range(2):
        close_states(together.state(m), alone[m].state(0), rtol=1e-5, atol=1e-6)


def test_entropy_coefficient_follows_each_members_age():
    """Same seed, same data, different ages: the "age" schedule trains them differently,
    the constant schedule (coefficient 0) alike."""
    rng = np.random.default_rng(5)
    data = [transitions(rng, 1) for _ in range(SMALL["n_steps"])]
    for schedule, differ in (("age", True), ("constant", False)):
        cfg = PPOLearner(entropy_schedule=schedule, ent_coef_start=0.5, ent_coef_end=0.0,
                         ent_decay_episodes=10.0, **SMALL)
        fresh = cfg.build(OBS, ACT, seed=0).get_state()
        old = dict(fresh, age=np.array(10.0))
        stacked = StackedPPO.build(cfg, OBS, ACT, [fresh, old], [0, 0])
        both = np.arange(2)
        for obs, nxt, rew, disc, term, _ in data:
            two = (np.repeat(x, 2, axis=0) for x in (obs, nxt, rew, disc, term))
            obs2, nxt2, rew2, disc2, term2 = two
            stacked.observe(both, obs2, np.zeros(2, np.int64), rew2, nxt2, disc2, term2,
                            np.ones(2, dtype=bool))
        assert stacked.updates.tolist() == [1, 1]
        w0, w1 = (stacked.state(m)["actor.0.weight"] for m in range(2))
        assert (not np.array_equal(w0, w1)) is differ


def test_fresh_members_equal_fresh_agents_exactly():
    cfg = PPOLearner(**SMALL)
    stacked = StackedPPO.build(cfg, OBS, ACT, [None, None], [4, 5])
    for m, s in enumerate((4, 5)):
        want = cfg.build(OBS, ACT, seed=s).get_state()
        got = stacked.state(m)
        assert got.keys() == want.keys()
        for k in want:
            assert got[k].dtype == want[k].dtype and np.array_equal(got[k], want[k]), k


def test_greedy_acts_of_repeated_members_equal_act_batch():
    """Maturity asks for many rows per member, in any order."""
    cfg = PPOLearner(**SMALL)
    seeds = [0, 1, 2]
    agents = [cfg.build(OBS, ACT, seed=s) for s in seeds]
    stacked = StackedPPO.build(cfg, OBS, ACT, [None] * 3, seeds)
    rng = np.random.default_rng(3)
    members = np.array([2, 0, 2, 2, 1, 0, 2])
    obs = rng.uniform(-1, 1, (members.size, 3)).astype(np.float32)
    logits = stacked.logits(members, obs)
    for j, m in enumerate(members.tolist()):
        want = agents[m].act_batch(obs[j:j + 1])[0]
        assert stacked.act(members, obs, explore=False)[j] == want
        ref = mlp_outputs(agents[m].get_state(), "actor", obs[j], np.tanh)
        np.testing.assert_allclose(logits[j], ref, rtol=1e-5, atol=1e-6)


def test_training_moves_only_members_that_train_and_small_finish_is_a_no_op():
    cfg = PPOLearner(**SMALL)
    stacked = StackedPPO.build(cfg, OBS, ACT, [None, None], [0, 1])
    before = stacked.state(1)
    rng = np.random.default_rng(1)
    one = np.array([0])
    for _ in range(cfg.n_steps):
        obs, nxt, rew, disc, term, fb = transitions(rng, 1)
        stacked.observe(one, obs, np.array([1]), rew, nxt, disc, term, np.ones(1, bool))
    obs, nxt, rew, disc, term, fb = transitions(rng, 1)
    stacked.observe(np.array([1]), obs, np.array([1]), rew, nxt, disc, term, np.ones(1, bool))
    stacked.finish(np.array([1]))  # one transition: nothing to train on
    assert stacked.updates.tolist() == [1, 0] and stacked.size.tolist() == [0, 0]
    after = stacked.state(1)
    for k in before:
        assert np.array_equal(before[k], after[k])
    assert not np.array_equal(stacked.state(0)["actor.0.weight"], before["actor.0.weight"])


def test_state_round_trip_and_pickle():
    cfg = PPOLearner(**SMALL)
    stacked = StackedPPO.build(cfg, OBS, ACT, [None], [0])
    rng = np.random.default_rng(4)
    for _ in range(cfg.n_steps):
        obs, nxt, rew, disc, term, fb = transitions(rng, 1)
        stacked.observe(np.array([0]), obs, np.array([2]), rew, nxt, disc, term, fb)
    stacked.end_episode(np.array([0]))
    state = stacked.state(0)
    assert float(state["age"]) == 1.0
    again = StackedPPO.build(cfg, OBS, ACT, [state], [0])
    agent = cfg.build(OBS, ACT, seed=0)
    agent.set_state(state)
    for k in state:
        assert np.array_equal(again.state(0)[k], state[k])
        assert np.array_equal(agent.get_state()[k], state[k])
    back = pickle.loads(pickle.dumps(stacked))
    assert np.array_equal(back.flat.numpy(), stacked.flat.numpy())
    obs = rng.uniform(-1, 1, (1, 3)).astype(np.float32)
    assert back.act(np.array([0]), obs)[0] == stacked.act(np.array([0]), obs)[0]
    loaded = pickle.loads(pickle.dumps(state))
    for k in state:
        assert np.array_equal(loaded[k], state[k])


def test_one_hot_observations():
    space = spaces.Discrete(5)
    cfg = PPOLearner(obs_encoding="one_hot", **SMALL)
    agent = cfg.build(space, ACT, seed=7)
    stacked = StackedPPO.build(cfg, space, ACT, [None], [7])
    states = np.array([0, 3, 4, 1])
    got = stacked.act(np.zeros(4, np.int64), states, explore=False)
    assert got.tolist() == agent.act_batch(states).tolist()


def test_bad_input():
    cfg = PPOLearner(**SMALL)
    with pytest.raises(TypeError, match="config"):
        StackedPPO.build("ppo", OBS, ACT, [None], [0])
    with pytest.raises(ValueError, match="seeds"):
        StackedPPO.build(cfg, OBS, ACT, [None, None], [0])
    with pytest.raises(ValueError, match="state keys"):
        StackedPPO.build(cfg, OBS, ACT, [{"actor.0.weight": np.zeros((2, 2))}], [0])
    stacked = StackedPPO.build(cfg, OBS, ACT, [None, None], [0, 1])
    obs = np.zeros((1, 3), np.float32)
    with pytest.raises(ValueError, match="members"):
        stacked.act(np.array([2]), obs)
    with pytest.raises(ValueError, match="members"):
        stacked.act(np.array([0.5]), obs)
    with pytest.raises(ValueError, match="obs"):
        stacked.act(np.array([0, 1]), obs)
    one = np.ones(1)
    with pytest.raises(ValueError, match="rewards"):
        stacked.observe(np.array([0]), obs, np.zeros(1, np.int64), np.ones(2), obs, one,
                        np.zeros(1, bool), np.ones(1, bool))
