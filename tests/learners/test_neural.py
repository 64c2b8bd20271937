import pickle

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from evorl_deap.learners import DQNLearner, PPOLearner, run_episode, train

from .helpers import mlp_outputs

BOX = spaces.Box(-1.0, 1.0, (3,), np.float32)
CONFIGS = [DQNLearner(hidden=(8,)), PPOLearner(hidden=(8,))]
IDS = ["dqn", "ppo"]


def build(cfg, seed=0, obs=BOX, n=2):
    return cfg.build(obs, spaces.Discrete(n), seed=seed)


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_state_is_plain_numpy_with_age(cfg):
    state = build(cfg).get_state()
    assert float(state["age"]) == 0.0 and state["age"].shape == ()
    assert all(isinstance(v, np.ndarray) for v in state.values())
    prefixes = {k.split(".")[0] for k in state if k != "age"}
    # DQN's default also carries Adam's moments and step count (zeros and 0 before training)
    # and its replay buffer's newest transitions (none yet).
    dqn = {"q_net", "adam_m", "adam_v", "adam_step", "replay"}
    assert prefixes == (dqn if isinstance(cfg, DQNLearner) else {"actor", "critic"})


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_average_identical_and_mean(cfg):
    a, b = build(cfg, 0).get_state(), build(cfg, 1).get_state()
    b["age"] = np.array(6.0)
    same = cfg.average([a, a])
    mean = cfg.average([a, b])
    for k in a:
        np.testing.assert_allclose(same[k], a[k], rtol=0, atol=0)
        np.testing.assert_allclose(mean[k], (a[k].astype(np.float64) + b[k]) / 2, rtol=1e-6)
    assert float(mean["age"]) == 3.0
    with pytest.raises(ValueError, match="merge"):
        cfg.average([a, b], merge="visits")


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_set_state_changes_actions(cfg):
    a, b = build(cfg, 0), build(cfg, 1)
    obs = np.random.default_rng(0).uniform(-1, 1, (200, 3)).astype(np.float32)
    b.set_state(a.get_state())
    np.testing.assert_array_equal(a.act_batch(obs), b.act_batch(obs))
    assert [a.act(o, explore=False) for o in obs[:20]] == list(a.act_batch(obs[:20]))


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_perturb_changes_about_indpb_of_weights(cfg):
    big = type(cfg)(hidden=(64, 64))
    state = build(big).get_state()
    out = big.perturb(state, np.random.default_rng(0), 0.1)
    weights = [k for k in state if k.startswith(big.LEARNABLE)]
    changed = sum(np.sum(out[k] != state[k]) for k in weights)
    total = sum(state[k].size for k in weights)
    assert 0.09 < changed / total < 0.11
    assert float(out["age"]) == float(state["age"])
    assert all(out[k].dtype == state[k].dtype for k in state)
    diff = np.concatenate([(out[k] - state[k]).ravel() for k in weights])
    assert np.std(diff[diff != 0]) == pytest.approx(big.perturb_sigma, rel=0.1)


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_bad_input(cfg):
    name = type(cfg).__name__
    with pytest.raises(TypeError, match="action_space must be gymnasium.spaces.Discrete"):
        cfg.build(BOX, spaces.Box(-1, 1, (1,)))
    with pytest.raises(ValueError, match="obs_encoding='one_hot'"):
        type(cfg)(obs_encoding="none").build(spaces.Discrete(4), spaces.Discrete(2))
    with pytest.raises(ValueError, match=r"obs_encoding must be one of \['auto'"):
        type(cfg)(obs_encoding="onehot")
    for encoding in ("one_hot", "auto"):
        agent = type(cfg)(obs_encoding=encoding, hidden=(8,)).build(spaces.Discrete(4),
                                                                    spaces.Discrete(2))
        assert agent.act_batch(np.array([0, 1, 2, 3])).shape == (4,)
        assert agent.act(3) in (0, 1)
    with pytest.raises(ValueError, match="obs_encoding"):
        type(cfg)(obs_encoding="one_hot").build(BOX, spaces.Discrete(2))
    state = build(cfg).get_state()
    key = next(k for k in state if k.endswith("0.weight"))
    state[key] = np.zeros((2, 2), dtype=np.float32)
    with pytest.raises(ValueError, match=rf"state\['{key}'\] has shape \(2, 2\).*\(8, 3\)"):
        build(cfg).set_state(state)
    with pytest.raises(ValueError, match="hidden"):
        type(cfg)(hidden=(0,))
    with pytest.raises(ValueError, match="num_threads"):
        type(cfg)(num_threads=0)
    with pytest.raises(ValueError, match="batch_size"):
        type(cfg)(batch_size=0)
    assert name in repr(cfg)


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_config_pickles_and_threads_are_set(cfg):
    assert pickle.loads(pickle.dumps(cfg)) == cfg
    build(cfg)
    assert torch.get_num_threads() == cfg.num_threads


def test_dqn_epsilon_schedules():
    steps = build(DQNLearner(hidden=(4,), epsilon_schedule="steps", epsilon_decay_steps=10))
    obs = np.zeros(3, dtype=np.float32)
    for _ in range(5):
        steps.observe(obs, 0, 1.0, obs, 0.99, False)
    assert steps.epsilon == pytest.approx(0.525)
    age = build(DQNLearner(hidden=(4,), epsilon_decay_episodes=4))
    age.end_episode()
    assert age.epsilon == pytest.approx(1.0 - 0.95 / 4)


def test_dqn_skip_does_not_store_and_zero_does():
    skip = build(DQNLearner(hidden=(4,)))
    zero = build(DQNLearner(hidden=(4,), rewardless="zero"))
    obs = np.zeros(3, dtype=np.float32)
    for agent in (skip, zero):
        agent.observe(obs, 1, 0.0, obs, 0.99, False, feedback=False)
        agent.observe(obs, 0, 1.0, obs, 0.99, True, feedback=True)
    assert skip.stored == 1 and zero.stored == 2
    rows = zero.get_state()
    assert list(rows["replay.reward"]) == [0.0, 1.0]
    assert list(rows["replay.discount"]) == pytest.approx([0.99] * 2)


def test_ppo_skip_breaks_chain_and_finish_trains():
    cfg = PPOLearner(hidden=(4,), n_steps=100)
    agent = build(cfg)
    obs = np.zeros(3, dtype=np.float32)
    agent.observe(obs, 0, 1.0, obs, 0.9, False)
    agent.observe(obs, 0, 0.0, obs, 0.9, False, feedback=False)
    agent.observe(obs, 1, 1.0, obs, 0.9, False)
    assert agent.buffered == 2 and agent.stack.chain_breaks(0) == [True, False]
    before = agent.get_state()
    agent.finish()
    assert agent.updates == 1 and agent.buffered == 0
    after = agent.get_state()
    assert any(not np.array_equal(before[k], after[k]) for k in before)
    zero = build(PPOLearner(hidden=(4,), rewardless="zero"))
    zero.observe(obs, 0, 0.0, obs, 0.9, False, feedback=False)
    assert zero.buffered == 1


def test_ppo_entropy_schedule_follows_age():
    agent = build(PPOLearner(hidden=(4,), entropy_schedule="age", ent_coef_start=0.02,
                             ent_coef_end=0.0, ent_decay_episodes=10))
    assert agent.ent_coef == 0.02
    for _ in range(5):
        agent.end_episode()
    assert agent.ent_coef == pytest.approx(0.01)
    assert build(PPOLearner(hidden=(4,))).ent_coef == 0.0


def _greedy(env, agent, n=10):
    return np.mean([run_episode(env, agent, explore=False, learn=False, seed=500 + i)
                    .true_return for i in range(n)])


@pytest.mark.parametrize(
    "cfg, episodes",
    [
        (DQNLearner(epsilon_decay_episodes=20, train_freq=2, learning_rate=2e-3,
                    target_update_interval=100), 40),
        (PPOLearner(), 100),
    ],
    ids=IDS,
)
def test_improves_on_cartpole_and_same_seed_same_state(cfg, episodes):
    env = gym.make("CartPole-v1")
    agent = cfg.build(env.observation_space, env.action_space, seed=0)
    before = _greedy(env, agent)
    train(env, agent, episodes, seed=0)
    after = _greedy(env, agent)
    assert after > max(2 * before, 40.0)
    again = cfg.build(env.observation_space, env.action_space, seed=0)
    train(env, again, 10, seed=0)
    first = cfg.build(env.observation_space, env.action_space, seed=0)
    train(env, first, 10, seed=0)
    s1, s2 = first.get_state(), again.get_state()
    for k in s1:
        np.testing.assert_array_equal(s1[k], s2[k])
    other = cfg.build(env.observation_space, env.action_space, seed=1).get_state()
    assert any(not np.array_equal(other[k], s1[k]) for k in s1 if k != "age")


@pytest.mark.parametrize("cfg", [DQNLearner(learning_starts=1, batch_size=4),
                                 PPOLearner(n_steps=8, batch_size=4, n_epochs=1)])
def test_a_pickled_live_learner_acts_with_its_trained_weights(cfg):
    import gymnasium as gym

    from evorl_deap.learners import train

    env = gym.make("CartPole-v1")
    live = cfg.build(env.observation_space, env.action_space, seed=0)
    train(env, live, 2, seed=0)
    copy = pickle.loads(pickle.dumps(live))
    train(env, copy, 1)  # training the copy must move the weights its greedy act reads
    assert any(not np.array_equal(v, live.get_state()[k]) for k, v in copy.get_state().items())
    obs = np.random.default_rng(0).normal(size=(64, 4)).astype(np.float32)
    dqn = isinstance(cfg, DQNLearner)
    expected = mlp_outputs(copy.get_state(), "q_net" if dqn else "actor", obs,
                           (lambda x: np.maximum(x, 0.0)) if dqn else np.tanh)
    clear = np.abs(expected[:, 0] - expected[:, 1]) > 1e-4  # rounding decides the others
    np.testing.assert_array_equal(copy.act_batch(obs)[clear], expected.argmax(axis=1)[clear])
    assert [copy.act(o, False) for o in obs[clear]] == expected.argmax(axis=1)[clear].tolist()


def test_dqn_weight_init_choices_are_seeded_and_bounded():
    env = gym.make("CartPole-v1")
    uni = DQNLearner(weight_init="uniform", hidden=(16,))
    a = uni.build(env.observation_space, env.action_space, seed=3).get_state()
    b = uni.build(env.observation_space, env.action_space, seed=3).get_state()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    w, bias = a["q_net.0.weight"], a["q_net.0.bias"]
    bound = 1 / np.sqrt(4)  # 1/sqrt(fan_in), as nn.Linear
    assert np.abs(w).max() <= bound and np.abs(bias).max() <= bound and np.any(bias != 0)
    orth = DQNLearner(hidden=(16,)).build(env.observation_space, env.action_space, seed=3)
    o = orth.get_state()
    assert not np.any(o["q_net.0.bias"])
    wo = o["q_net.0.weight"]  # (16, 4): orthonormal columns times sqrt(2)
    np.testing.assert_allclose(wo.T @ wo, 2 * np.eye(4), atol=1e-5)
    with pytest.raises(ValueError, match="weight_init"):
        DQNLearner(weight_init="xavier")


@pytest.mark.parametrize(
    "space, encoding, expected",
    [
        (spaces.Discrete(5), "auto", "one_hot"),
        (spaces.Discrete(5), "one_hot", "one_hot"),
        (spaces.Box(-1.0, 1.0, (3,)), "auto", "none"),
        (spaces.Box(-1.0, 1.0, (3,)), "none", "none"),
        (spaces.Discrete(5), "none", ValueError),
        (spaces.Box(-1.0, 1.0, (3,)), "one_hot", ValueError),
        (spaces.MultiBinary(3), "auto", TypeError),
        (spaces.Discrete(5), "bits", ValueError),
    ],
)
def test_obs_encoding_choice(space, encoding, expected):
    def encoder():
        live = DQNLearner(hidden=(4,), obs_encoding=encoding).build(space, spaces.Discrete(2))
        return "one_hot" if live.stack.encoder.one_hot else "none"

    if isinstance(expected, str):
        assert encoder() == expected
    else:
        with pytest.raises(expected):
            encoder()


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_default_encoding_one_hots_a_discrete_space(cfg):
    assert cfg.obs_encoding == "auto"
    agent = type(cfg)(hidden=(8,)).build(spaces.Discrete(6, start=2), spaces.Discrete(3))
    np.testing.assert_array_equal(agent.act_batch(np.arange(2, 8)).shape, (6,))
