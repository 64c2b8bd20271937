import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv as GymCartPoleVectorEnv

from evorl_deap.envs import cartpole
from evorl_deap.envs.cartpole import CartPoleVectorEnv

from .reference import run_against_reference


def test_random_trajectories_match_reference_bit_for_bit():
    n = 300
    ours = CartPoleVectorEnv(n, max_episode_steps=200)
    refs = [gym.make("CartPole-v1", max_episode_steps=200) for _ in range(n)]
    obs, _ = ours.reset(seed=list(range(n)))
    for i, ref in enumerate(refs):
        assert np.array_equal(obs[i], ref.reset(seed=i)[0])
    counts = run_against_reference(ours, refs, 120, np.random.default_rng(1))
    assert counts["terminated"] > n and counts["autoreset"] > n


def test_edge_states_copied_from_reference_match():
    n = 200
    rng = np.random.default_rng(2)
    states = np.column_stack([
        rng.uniform(-2.5, 2.5, n), rng.uniform(-3, 3, n),
        rng.uniform(-0.25, 0.25, n), rng.uniform(-3.5, 3.5, n),
    ])
    actions = rng.integers(0, 2, n)
    new, term = cartpole.step_batch(states, actions)
    ref = gym.make("CartPole-v1").unwrapped
    ref.reset(seed=0)
    for i in range(n):
        ref.state = states[i].copy()
        ref.steps_beyond_terminated = None  # a fresh state, not a step past the last end
        obs, _, r_term, _, _ = ref.step(int(actions[i]))
        assert np.array_equal(new[i], ref.state) and term[i] == r_term
        assert np.array_equal(cartpole.obs_batch(new[i:i + 1])[0], obs)
    assert 0 < term.sum() < n


@pytest.mark.parametrize("env_id, limit", [("CartPole-v0", 200), ("CartPole-v1", 500)])
def test_registered_truncation_limit(env_id, limit):
    assert gym.spec(env_id).max_episode_steps == limit
    ours = CartPoleVectorEnv(2, max_episode_steps=limit)
    ours.reset(seed=0)
    trunc_at = []
    for t in range(1, limit + 2):
        ours.state = np.zeros((2, 4))  # upright and still before every step: never fails
        _, reward, term, trunc, _ = ours.step(np.full(2, t % 2, dtype=np.int64))
        assert not term.any()
        if trunc.any():
            trunc_at.append(t)
    assert trunc_at == [limit] and reward.tolist() == [0.0, 0.0]  # last: the autoreset step


def test_int_seed_matches_sync_vector_env():
    n = 5
    ours = CartPoleVectorEnv(n, max_episode_steps=30)
    sync = gym.make_vec("CartPole-v1", n, vectorization_mode="sync", max_episode_steps=30)
    o1, _ = ours.reset(seed=42)
    o2, _ = sync.reset(seed=42)
    assert np.array_equal(o1, o2)
    rng = np.random.default_rng(3)
    for _ in range(60):
        a = rng.integers(0, 2, n)
        r1, r2 = ours.step(a), sync.step(a)
        assert np.array_equal(r1[0], r2[0])
        for k in (1, 2, 3):
            assert r1[k].tolist() == r2[k].tolist()


def test_row_trajectory_does_not_depend_on_batch_size():
    small, big = CartPoleVectorEnv(1, 40), CartPoleVectorEnv(4, 40)
    o_small, _ = small.reset(seed=[9])
    o_big, _ = big.reset(seed=[1, 2, 9, 3])
    rng = np.random.default_rng(4)
    for _ in range(150):  # several episodes: the rows' autoresets come at different times
        a = rng.integers(0, 2, 4)
        assert np.array_equal(o_small[0], o_big[2])
        o_small = small.step(a[2:3])[0]
        o_big = big.step(a)[0]


def test_reset_batch_forms():
    per_row = cartpole.reset_batch([np.random.default_rng(s) for s in (4, 5)])
    for row, s in zip(per_row, (4, 5)):
        ref = gym.make("CartPole-v1").unwrapped
        ref.reset(seed=s)
        assert np.array_equal(row, ref.state)
    # One generator: the block gymnasium's own CartPoleVectorEnv draws.
    gym_vec = GymCartPoleVectorEnv(num_envs=7)
    g_obs, _ = gym_vec.reset(seed=8)
    block = cartpole.reset_batch(np.random.default_rng(8), n=7)
    assert np.array_equal(block, gym_vec.state.T)
    assert np.array_equal(cartpole.obs_batch(block), g_obs)
    with pytest.raises(ValueError, match="n is required"):
        cartpole.reset_batch(np.random.default_rng(0))


def test_sutton_barto_reward():
    env = CartPoleVectorEnv(2, sutton_barto_reward=True)
    env.reset(seed=0)
    env.state = np.array([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.2094, 3.0]])
    _, reward, term, _, _ = env.step(np.array([1, 1]))
    assert term.tolist() == [False, True] and reward.tolist() == [0.0, -1.0]
    with pytest.raises(TypeError, match="sutton_barto_reward"):
        CartPoleVectorEnv(2, sutton_barto_reward=1)


def test_pickled_env_continues_identically():
    env = CartPoleVectorEnv(8, max_episode_steps=25)
    env.reset(seed=11)
    env.step(np.zeros(8, dtype=np.int64))
    copy = pickle.loads(pickle.dumps(env))
    for act in np.random.default_rng(0).integers(0, 2, (60, 8)):
        assert np.array_equal(env.step(act)[0], copy.step(act)[0])


def test_bad_input():
    with pytest.raises(ValueError, match="num_envs"):
        CartPoleVectorEnv(0)
    env = CartPoleVectorEnv(3)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(3, dtype=np.int64))
    env.reset(seed=0)
    for bad in (np.zeros(2, dtype=np.int64), np.array([0, 1, 2]), np.zeros(3)):
        with pytest.raises(ValueError, match="actions"):
            env.step(bad)
    with pytest.raises(ValueError, match="state"):
        cartpole.step_batch(np.zeros((3, 2)), np.zeros(3, dtype=np.int64))
