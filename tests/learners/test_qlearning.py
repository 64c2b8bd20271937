import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

from evorl_deap.envs.binning import make_binning
from evorl_deap.learners import QLearner, run_episode, train

from .helpers import ChainEnv

BOX = spaces.Box(0.0, 1.0, (2,), np.float64)


def small(cfg=None, seed=0):
    cfg = cfg or QLearner(bins=2, ranges=((0.0, 1.0), (0.0, 1.0)))
    return cfg.build(BOX, spaces.Discrete(3), seed=seed)


@pytest.mark.parametrize(
    "reward, discount, terminated, feedback, mode, expected",
    [
        (1.0, 0.5, False, True, "skip", 0.2 * (1.0 + 0.5 * 4.0)),
        (1.0, 0.5, True, True, "skip", 0.2 * 1.0),
        (1.0, 0.25, False, True, "zero", 0.2 * (1.0 + 0.25 * 4.0)),
        (0.0, 0.5, False, False, "skip", 0.0),  # no feedback: unchanged
        (0.0, 0.5, False, False, "zero", 0.2 * (0.0 + 0.5 * 4.0)),  # used with the reward 0
    ],
)
def test_update_rule_table(reward, discount, terminated, feedback, mode, expected):
    cfg = QLearner(bins=2, ranges=((0.0, 1.0), (0.0, 1.0)), rewardless=mode, learning_rate=0.2)
    agent = small(cfg)
    state = agent.get_state()
    state["q"][3] = [4.0, 1.0, -1.0]  # next cell (0.9, 0.9)
    agent.set_state(state)
    agent.observe(np.array([0.1, 0.1]), 2, reward, np.array([0.9, 0.9]), discount, terminated,
                  feedback)
    out = agent.get_state()
    assert out["q"][0, 2] == pytest.approx(expected)
    assert out["visits"][0, 2] == (0.0 if (mode == "skip" and not feedback) else 1.0)


def test_default_cells_are_the_environments_bins():
    env = gym.make("CartPole-v1")
    agent = QLearner().build(env.observation_space, env.action_space, env_id="CartPole-v1")
    assert agent.binning == make_binning(env.observation_space, env_id="CartPole-v1")
    given = make_binning(env.observation_space, bins=4, env_id="CartPole-v1")
    assert QLearner().build(env.observation_space, env.action_space, binning=given).binning is given
    own = QLearner(bins=6).build(env.observation_space, env.action_space, binning=given)
    assert own.binning.counts == (6,) * 4 and own.binning.low == given.low
    assert agent.get_state()["q"].shape == (10_000, 2)


def test_discrete_observations_are_their_own_cells():
    agent = QLearner().build(spaces.Discrete(5), spaces.Discrete(2))
    assert agent.get_state()["q"].shape == (5, 2)
    assert agent.act_batch(np.array([0, 4])).dtype == np.int64


def test_epsilon_schedules():
    age = small(QLearner(bins=2, ranges=((0, 1), (0, 1)), epsilon_decay_episodes=10))
    assert age.epsilon == 1.0
    for _ in range(5):
        age.end_episode()
    assert age.epsilon == pytest.approx(0.525) and age.age == 5.0
    for _ in range(20):
        age.end_episode()
    assert age.epsilon == 0.05
    const = small(QLearner(bins=2, ranges=((0, 1), (0, 1)), epsilon_schedule="constant"))
    const.end_episode()
    assert const.epsilon == 0.1
    # inherited age continues the decay
    fresh = small(QLearner(bins=2, ranges=((0, 1), (0, 1)), epsilon_decay_episodes=10))
    s = fresh.get_state()
    s["age"] = np.array(5.0)
    fresh.set_state(s)
    assert fresh.epsilon == pytest.approx(0.525)


def test_average_identical_and_mean():
    a = small(seed=0).get_state()
    rng = np.random.default_rng(0)
    a["q"] = rng.normal(size=a["q"].shape)
    a["visits"] = rng.integers(0, 5, a["visits"].shape).astype(float)
    a["age"] = np.array(4.0)
    b = {k: v * 3 + 1 for k, v in a.items()}
    cfg = QLearner()
    same = cfg.average([a, a])
    for k in a:
        np.testing.assert_allclose(same[k], a[k])
    mean = cfg.average([a, b])
    for k in a:
        np.testing.assert_allclose(mean[k], (a[k] + b[k]) / 2)
    assert mean["age"].shape == ()


def test_visit_weighted_merge_hand_made():
    cfg = QLearner(q_init=-1.0)
    a = {"q": np.array([[2.0, 5.0], [-1.0, 7.0]]), "visits": np.array([[1.0, 0.0], [0.0, 3.0]]),
         "age": np.array(10.0)}
    b = {"q": np.array([[4.0, 9.0], [-1.0, 3.0]]), "visits": np.array([[3.0, 2.0], [0.0, 1.0]]),
         "age": np.array(20.0)}
    out = cfg.average([a, b], merge="visits")
    np.testing.assert_allclose(out["q"], [[(2 + 12) / 4, 9.0], [-1.0, (21 + 3) / 4]])
    np.testing.assert_allclose(out["visits"], [[2.0, 1.0], [0.0, 2.0]])
    assert float(out["age"]) == 15.0
    with pytest.raises(ValueError, match="merge"):
        cfg.average([a, b], merge="max")


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.floats(-50, 50), min_size=4, max_size=4),
    st.lists(st.integers(0, 4), min_size=4, max_size=4),
    st.lists(st.floats(-50, 50), min_size=4, max_size=4),
    st.lists(st.integers(0, 4), min_size=4, max_size=4),
)
def test_visit_merge_is_bounded_by_visited_parents(q1, v1, q2, v2):
    cfg = QLearner(q_init=0.0)
    a = {"q": np.reshape(q1, (2, 2)), "visits": np.reshape(v1, (2, 2)).astype(float),
         "age": np.array(0.0)}
    b = {"q": np.reshape(q2, (2, 2)), "visits": np.reshape(v2, (2, 2)).astype(float),
         "age": np.array(0.0)}
    out = cfg.average([a, b], merge="visits")["q"]
    for i in np.ndindex(2, 2):
        vals = [s["q"][i] for s in (a, b) if s["visits"][i] > 0]
        if vals:
            assert min(vals) - 1e-9 <= out[i] <= max(vals) + 1e-9
        else:
            assert out[i] == 0.0


def test_perturb_changes_about_indpb_of_q_only():
    state = QLearner().build(gym.make("CartPole-v1").observation_space, spaces.Discrete(2),
                             env_id="CartPole-v1").get_state()
    out = QLearner().perturb(state, np.random.default_rng(3), 0.1)
    changed = np.mean(out["q"] != state["q"])
    assert 0.09 < changed < 0.11
    np.testing.assert_array_equal(out["visits"], state["visits"])
    assert float(out["age"]) == float(state["age"])
    assert out is not state and np.all(state["q"] == 0.0)  # input untouched
    again = QLearner().perturb(state, np.random.default_rng(3), 0.1)
    np.testing.assert_array_equal(out["q"], again["q"])
    big = QLearner().perturb(state, np.random.default_rng(3), 1.0, sigma=5.0)
    assert 4.5 < np.std(big["q"]) < 5.5


def test_improves_on_cartpole_and_is_deterministic():
    env = gym.make("CartPole-v1")

    def run(seed):
        agent = QLearner().build(env.observation_space, env.action_space, seed=seed,
                                 env_id="CartPole-v1")
        train(env, agent, 300, seed=seed)
        score = np.mean([run_episode(env, agent, explore=False, learn=False, seed=100 + i)
                         .true_return for i in range(10)])
        return agent.get_state(), score

    s1, score = run(0)
    s2, _ = run(0)
    s3, _ = run(1)
    assert score > 60  # untrained greedy: about 9.5 (always pushes left)
    for k in s1:
        np.testing.assert_array_equal(s1[k], s2[k])
    assert not np.array_equal(s1["q"], s3["q"])
    assert float(s1["age"]) == 300.0


def test_config_pickles_and_learner_state_pickles():
    cfg = QLearner(bins=(3, 4), ranges=((0, 1), (0, 1)), epsilon_schedule="constant")
    assert pickle.loads(pickle.dumps(cfg)) == cfg
    agent = small()
    agent.observe(np.array([0.1, 0.1]), 1, 1.0, np.array([0.2, 0.7]), 0.9, False)
    state = pickle.loads(pickle.dumps(agent.get_state()))
    other = small(seed=5)
    other.set_state(state)
    np.testing.assert_array_equal(other.get_state()["q"], agent.get_state()["q"])
    assert pickle.loads(pickle.dumps(agent)).get_state()["visits"].sum() == 1


def test_bad_input():
    with pytest.raises(TypeError, match="action_space must be gymnasium.spaces.Discrete"):
        QLearner().build(BOX, spaces.Box(-1, 1, (1,)))
    agent = small()
    bad = agent.get_state()
    bad["q"] = np.zeros((3, 3))
    with pytest.raises(ValueError, match=r"state\['q'\] has shape \(3, 3\).*\(4, 3\)"):
        agent.set_state(bad)
    with pytest.raises(ValueError, match="missing \\['visits'\\]"):
        agent.set_state({"q": np.zeros((4, 3)), "age": np.array(0.0)})
    for kwargs, name in [({"gamma": 1.5}, "gamma"), ({"rewardless": "drop"}, "rewardless"),
                         ({"epsilon_schedule": "exp"}, "epsilon_schedule"),
                         ({"learning_rate": 0.0}, "learning_rate"), ({"epsilon": -0.1}, "epsilon")]:
        with pytest.raises(ValueError, match=name):
            QLearner(**kwargs)
    with pytest.raises(TypeError, match="gamma"):
        QLearner(gamma="0.9")
    with pytest.raises(TypeError, match="rng"):
        QLearner().perturb(agent.get_state(), 0, 0.1)
    with pytest.raises(ValueError, match="indpb"):
        QLearner().perturb(agent.get_state(), np.random.default_rng(0), 1.5)
    with pytest.raises(ValueError, match="non-empty"):
        QLearner().average([])


def test_chain_values_learn_discounted_returns():
    env = ChainEnv([0.0, 0.0, 1.0])
    cfg = QLearner(bins=4, ranges=((0.0, 4.0),), gamma=0.5, learning_rate=1.0,
                   epsilon_schedule="constant", epsilon=0.0)
    agent = cfg.build(env.observation_space, env.action_space, seed=0)
    for _ in range(3):
        run_episode(env, agent)
    np.testing.assert_allclose(agent.get_state()["q"][:3, 0], [0.25, 0.5, 1.0])


@pytest.mark.parametrize(
    "bins, limit, ok",
    [
        (10, 10_000 * 2, True),       # exactly at the limit: built
        (10, 10_000 * 2 - 1, False),  # one entry over: refused
        (4, 1_000, True),
    ],
)
def test_table_size_limit_is_exact(bins, limit, ok):
    space = spaces.Box(-1.0, 1.0, shape=(4,) if bins == 10 else (3,))
    cfg = QLearner(bins=bins, max_table_entries=limit)
    if ok:
        agent = cfg.build(space, spaces.Discrete(2))
        assert agent.get_state()["q"].size <= limit
    else:
        with pytest.raises(ValueError, match=r"20,000 entries .* exceeds max_table_entries"):
            cfg.build(space, spaces.Discrete(2))


def test_oversized_table_error_names_bins_and_the_network_learners():
    from evorl_deap.learners.qlearning import MAX_TABLE_ENTRIES

    space = spaces.Box(-1.0, 1.0, shape=(8,))
    with pytest.raises(ValueError) as info:
        QLearner(bins=10).build(space, spaces.Discrete(4))
    text = str(info.value)
    assert "100,000,000 cells" in text and "400,000,000 entries (6.40 GB" in text
    assert "bins=5 gives 390,625 cells" in text and "DQN or PPO" in text
    assert f"max_table_entries={MAX_TABLE_ENTRIES:,}" in text
    with pytest.raises(ValueError, match="max_table_entries must be an int >= 1"):
        QLearner(max_table_entries=0)
