import pickle

import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

from evorl_deap.envs.binning import make_binning
from evorl_deap.learners import QLearner
from evorl_deap.learners.batched_q import MemberUniforms, StackedQ, td_update

OBS = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
ACT = spaces.Discrete(3)
BINNING = make_binning(OBS, bins=4)


def test_member_uniforms_replay_each_generator_in_order():
    u = MemberUniforms([1, 2, 3], block=4)
    refs = [np.random.default_rng(s) for s in (1, 2, 3)]
    rng = np.random.default_rng(0)
    for _ in range(40):  # several refills, members drawn unevenly
        members = np.flatnonzero(rng.random(3) < 0.6)
        got = u.take(members)
        assert got.tolist() == [refs[m].random() for m in members.tolist()]


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32), block=st.integers(1, 5))
def test_epsilon_greedy_is_its_definition_across_refills(seed, block):
    """The compiled pass against its definition in numpy: argmax (first of ties, first NaN),
    then one uniform to explore and one for the action, buffers refilled mid-call."""
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(4, 6, 3))
    q[:, :2] = 0.0
    q[1, 3, 1] = np.nan
    q[2, 4, 0] = np.nan
    eps = np.array([0.0, 0.5, 1.0, 0.3])
    fast, ref = MemberUniforms(range(4), block), MemberUniforms(range(4), block)
    for _ in range(50):
        members = np.flatnonzero(rng.random(4) < 0.7)
        cells = rng.integers(0, 6, members.size)
        got = fast.epsilon_greedy(q, members, cells, eps)
        want = q[members, cells].argmax(axis=1)
        wild = ref.take(members) < eps[members]
        if wild.any():
            want[wild] = (ref.take(members[wild]) * 3).astype(np.int64)
        assert got.tolist() == want.tolist()
    assert [g.random() for g in fast.rngs] == [g.random() for g in ref.rngs]


def test_observe_is_td_update_with_numpy_max():
    """Bit for bit against td_update on numpy's max (NaN propagates), skipped rows untouched."""
    config = QLearner(rewardless="skip")
    stacked = StackedQ.build(config, OBS, ACT, [None] * 3, [0, 1, 2], binning=BINNING)
    rng = np.random.default_rng(3)
    stacked.q[:] = rng.normal(size=stacked.q.shape)
    stacked.q[2, 5, 2] = np.nan
    before = stacked.q.copy()
    members, cells, actions = np.array([0, 1, 2]), np.array([1, 2, 3]), np.array([0, 2, 1])
    rewards, nxt, disc = np.array([0.5, -1.0, 2.0]), np.array([4, 6, 5]), np.array([0.99, 0.9, 1.0])
    term, fb = np.array([False, True, False]), np.array([True, False, True])
    stacked.observe(members, cells, actions, rewards, nxt, disc, term, fb)
    for r in (0, 2):
        m = members[r]
        want = td_update(before[m, cells[r], actions[r]], rewards[r], disc[r],
                         before[m, nxt[r]].max(), 1.0 - term[r], config.learning_rate)
        assert np.array_equal(stacked.q[m, cells[r], actions[r]], want, equal_nan=True)
    assert np.isnan(stacked.q[2, 3, 1])
    assert np.array_equal(stacked.q[1], before[1])
    assert stacked.visits.sum() == 2.0


def test_member_uniforms_bad_block():
    with pytest.raises(ValueError, match="block"):
        MemberUniforms([0], block=0)


configs = st.builds(
    QLearner,
    epsilon_schedule=st.sampled_from(["age", "constant"]),
    epsilon=st.sampled_from([0.0, 0.3, 1.0]),
    epsilon_decay_episodes=st.sampled_from([0.0, 3.0]),
    rewardless=st.sampled_from(["skip", "zero"]),
    q_init=st.sampled_from([0.0, 1.5]),
)


@settings(max_examples=25, deadline=None)
@given(config=configs, seed=st.integers(0, 2**32))
def test_stacked_members_equal_separate_agents(config, seed):
    """Random interleaved acts, transitions and episode ends: member i == agent i."""
    n = 3
    rng = np.random.default_rng(seed)
    seeds = [seed + i for i in range(n)]
    agents = [config.build(OBS, ACT, seed=s, binning=BINNING) for s in seeds]
    inherited = {"q": rng.normal(size=(16, 3)), "visits": np.ones((16, 3)), "age": np.array(2.0)}
    agents[1].set_state(inherited)
    stacked = StackedQ.build(config, OBS, ACT, [None, inherited, None], seeds, binning=BINNING)
    for _ in range(60):
        members = np.flatnonzero(rng.random(n) < 0.7)
        if members.size == 0:
            continue
        obs = rng.uniform(-1, 1, size=(members.size, 2)).astype(np.float32)
        nxt = rng.uniform(-1, 1, size=(members.size, 2)).astype(np.float32)
        cells, next_cells = BINNING.index_batch(obs), BINNING.index_batch(nxt)
        kind = rng.integers(3)
        if kind == 0:
            got = stacked.act(members, cells, explore=True)
            want = [agents[m].act(o, True) for m, o in zip(members.tolist(), obs)]
            assert got.tolist() == want
        elif kind == 1:
            actions = rng.integers(0, 3, members.size)
            rewards = rng.normal(size=members.size)
            discounts = rng.uniform(0.5, 1.0, members.size)
            term = rng.random(members.size) < 0.3
            fb = rng.random(members.size) < 0.7
            stacked.observe(members, cells, actions, rewards, next_cells, discounts, term, fb)
            for j, m in enumerate(members.tolist()):
                agents[m].observe(obs[j], int(actions[j]), float(rewards[j]), nxt[j],
                                  float(discounts[j]), bool(term[j]), bool(fb[j]))
        else:
            stacked.end_episode(members)
            for m in members.tolist():
                agents[m].end_episode()
        for m in range(n):
            assert stacked.epsilon[m] == agents[m].epsilon
    for m in range(n):
        want = agents[m].get_state()
        got = stacked.state(m)
        assert got.keys() == want.keys()
        for k in want:
            assert np.array_equal(got[k], want[k]), k
        greedy = stacked.act(np.array([m] * 16), np.arange(16), explore=False)
        assert greedy.tolist() == agents[m].q.argmax(axis=1).tolist()


def test_greedy_acts_draw_no_random_numbers():
    config = QLearner(epsilon_schedule="constant", epsilon=1.0)
    stacked = StackedQ.build(config, OBS, ACT, [None], [5], binning=BINNING)
    agent = config.build(OBS, ACT, seed=5, binning=BINNING)
    for _ in range(5):
        stacked.act(np.array([0]), np.array([0]), explore=False)
    obs = np.zeros(2, dtype=np.float32)
    got = [int(stacked.act(np.array([0]), BINNING.index_batch(obs[None]))[0]) for _ in range(20)]
    assert got == [agent.act(obs) for _ in range(20)]


def test_state_is_a_copy_and_pickles():
    stacked = StackedQ.build(QLearner(), OBS, ACT, [None, None], [0, 1], binning=BINNING)
    s = stacked.state(1)
    s["q"][:] = 7.0
    assert not (stacked.q[1] == 7.0).any()
    back = pickle.loads(pickle.dumps(stacked))
    assert np.array_equal(back.q, stacked.q)


def test_bad_input():
    with pytest.raises(TypeError, match="config"):
        StackedQ.build("q", OBS, ACT, [None], [0])
    with pytest.raises(ValueError, match="seeds"):
        StackedQ.build(QLearner(), OBS, ACT, [None, None], [0], binning=BINNING)
    with pytest.raises(ValueError, match="shape"):
        StackedQ.build(QLearner(), OBS, ACT,
                       [{"q": np.zeros((2, 3)), "visits": np.zeros((2, 3)), "age": 0.0}], [0],
                       binning=BINNING)
