import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from evorl_deap.envs import (
    AcrobotVectorEnv,
    MountainCarVectorEnv,
    RewardlessVectorEnv,
    make_env,
    make_vec_env,
    rewardless_batch,
)

PAPER_IDS = ["CartPole-v0", "CartPole-v1", "Acrobot-v1", "MountainCar-v0"]


@pytest.mark.parametrize(
    "env_id, backend, limit, threshold",
    [
        ("CartPole-v0", "CartPoleVectorEnv", 200, 195.0),
        ("CartPole-v1", "CartPoleVectorEnv", 500, 475.0),
        ("Acrobot-v1", "AcrobotVectorEnv", 500, -100.0),
        ("MountainCar-v0", "MountainCarVectorEnv", 200, -110.0),
        ("Pendulum-v1", "SyncVectorEnv", 200, None),
    ],
)
def test_backends_limits_and_next_step_autoreset(env_id, backend, limit, threshold):
    env = make_vec_env(env_id, 3, rewardless=0.2, seed=0)
    assert isinstance(env, RewardlessVectorEnv)
    inner = env.unwrapped
    assert type(inner).__name__ == backend
    assert inner.spec.max_episode_steps == limit and inner.spec.reward_threshold == threshold
    assert inner.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = env.reset()
    assert obs.shape == (3, *env.single_observation_space.shape)
    assert info["rewardless"].shape == (3,)


def test_cartpole_v0_keeps_its_200_step_limit():
    env = make_vec_env("CartPole-v0", 2, seed=0)
    env.reset()
    steps = 0
    # Alternate pushes keep the pole up long enough to reach the limit.
    while True:
        _, _, term, trunc, _ = env.step(np.array([steps % 2, steps % 2]))
        steps += 1
        if term.any() or trunc.any():
            break
    assert steps <= 200 and (term.any() or steps == 200)


@pytest.mark.parametrize("env_id", PAPER_IDS)
def test_batched_masking_marks_exactly_rows_in_masked_bins(env_id):
    env = make_vec_env(env_id, 64, rewardless=0.5, seed=3)
    obs, info = env.reset()
    assert np.array_equal(info["rewardless"], env.is_rewardless(obs))
    rng = np.random.default_rng(0)
    marked = 0
    for _ in range(60):
        obs, reward, term, trunc, info = env.step(rng.integers(0, env.single_action_space.n, 64))
        expected = np.array([env.is_rewardless(o) for o in obs])
        assert np.array_equal(info["rewardless"], expected)
        assert np.array_equal(info["rewardless"], rewardless_batch(env.binning, env.mask, obs))
        assert np.array_equal(info["bin"], env.binning.index_batch(obs))
        assert np.array_equal(reward, np.where(expected, 0.0, info["true_reward"]))
        assert reward.dtype == info["true_reward"].dtype
        marked += expected.sum()
    assert 0 < marked < 60 * 64


@pytest.mark.parametrize("env_id", PAPER_IDS)
def test_vector_mask_equals_single_env_mask_for_same_seed(env_id):
    single = make_env(env_id, 0.3, mask_seed=11)
    vec = make_vec_env(env_id, 2, 0.3, mask_seed=11)
    assert single.binning == vec.binning and np.array_equal(single.mask, vec.mask)
    assert vec.fraction == 0.3 and vec.n_rewardless == round(0.3 * vec.binning.n_bins)


def test_autoreset_step_has_zero_reward_and_alive_mask_gives_true_returns():
    n, limit = 8, 25
    env = RewardlessVectorEnv(MountainCarVectorEnv(n, max_episode_steps=limit), 0.3, seed=1)
    env.reset(seed=0)
    alive = np.ones(n, dtype=bool)
    returns = np.zeros(n)
    seen_autoreset = False
    for t in range(limit + 3):
        _, reward, term, trunc, info = env.step(np.full(n, 2))
        if t == limit:  # the step after truncation is the autoreset step
            assert np.all(info["true_reward"] == 0.0) and np.all(reward == 0.0)
            assert not (term | trunc).any()
            seen_autoreset = True
        returns += np.where(alive, info["true_reward"], 0.0)
        alive &= ~(term | trunc)
    assert seen_autoreset and np.all(returns == -limit)


def test_make_vec_env_seed_and_mask_seed():
    a = make_vec_env("Acrobot-v1", 4, 0.3, seed=5)
    b = make_vec_env("Acrobot-v1", 4, 0.3, seed=5)
    ref = AcrobotVectorEnv(4)
    oa, ob, oref = a.reset()[0], b.reset()[0], ref.reset(seed=5)[0]
    assert np.array_equal(oa, ob) and np.array_equal(oa, oref)
    assert np.array_equal(a.action_space.sample(), b.action_space.sample())
    c = make_vec_env("Acrobot-v1", 4, 0.3, seed=6, mask_seed=5)
    assert np.array_equal(c.mask, a.mask)
    assert not np.array_equal(c.reset()[0], oa)


def test_vector_and_single_env_agree_row_for_row():
    vec = make_vec_env("MountainCar-v0", 3, 0.4, seed=20, mask_seed=1)
    singles = [make_env("MountainCar-v0", 0.4, seed=20 + i, mask_seed=1) for i in range(3)]
    obs, info = vec.reset()
    for i, s in enumerate(singles):
        o, inf = s.reset()
        assert np.array_equal(obs[i], o) and info["rewardless"][i] == inf["rewardless"]
    rng = np.random.default_rng(2)
    for _ in range(50):
        a = rng.integers(0, 3, 3)
        obs, reward, _, _, info = vec.step(a)
        for i, s in enumerate(singles):
            o, r, _, _, inf = s.step(int(a[i]))
            assert np.array_equal(obs[i], o) and reward[i] == r
            assert info["rewardless"][i] == inf["rewardless"]


@pytest.mark.parametrize("num_envs", [0, -1, 1.5, True])
def test_bad_num_envs(num_envs):
    with pytest.raises(ValueError, match="num_envs"):
        make_vec_env("CartPole-v1", num_envs)


@pytest.mark.parametrize("bad", [-0.5, 1.01])
def test_bad_rewardless_fraction(bad):
    with pytest.raises(ValueError, match="rewardless"):
        make_vec_env("Acrobot-v1", 2, rewardless=bad)
    with pytest.raises(ValueError, match="fraction"):
        RewardlessVectorEnv(AcrobotVectorEnv(2), bad)


def test_bad_bins_and_ranges_on_vector_env():
    with pytest.raises(ValueError, match="bins"):
        make_vec_env("MountainCar-v0", 2, 0.3, bins=0)
    with pytest.raises(ValueError, match="low < high"):
        make_vec_env("MountainCar-v0", 2, 0.3, ranges=[(0.5, 0.5), None])


def test_custom_bins_and_ranges_reach_the_vector_binning():
    env = make_vec_env("MountainCar-v0", 2, 0.25, bins=(4, 8), ranges=[(-1.0, 0.5), None],
                       mask_seed=0)
    assert env.binning.counts == (4, 8) and env.binning.low[0] == -1.0
    assert env.mask.sum() == 8


def test_gym_make_kwargs_pass_through():
    env = make_env("MountainCar-v0", 0.1, seed=0, max_episode_steps=5)
    env.reset()
    for _ in range(4):
        assert not env.step(1)[3]
    assert env.step(1)[3]
    assert isinstance(env.unwrapped, gym.envs.classic_control.MountainCarEnv)


def test_stored_seed_is_used_by_the_first_reset_only():
    # A first reset with its own seed consumes make_env's seed too: later resets continue the
    # env's stream instead of restarting from the same state.
    env = make_env("CartPole-v1", 0.3, seed=5)
    first, _ = env.reset(seed=5)
    second, _ = env.reset()
    assert not np.array_equal(first, second)
    plain = make_env("CartPole-v1", 0.3, seed=5)
    a, _ = plain.reset()
    b, _ = plain.reset()
    np.testing.assert_array_equal(a, first)
    assert not np.array_equal(a, b)


@pytest.mark.parametrize(
    "env_id, kwargs, limit",
    [
        ("CliffWalking-v1", {}, 1000),                          # none registered: the cap
        ("CliffWalking-v1", {"max_episode_steps": 30}, 30),
        ("FrozenLake-v1", {}, 100),                             # registered: kept
        ("FrozenLake-v1", {"max_episode_steps": 7}, 7),
        ("CartPole-v0", {"max_episode_steps": 40}, 40),
        ("MountainCar-v0", {"max_episode_steps": 20}, 20),
    ],
)
def test_episode_caps_of_make_env_and_make_vec_env(env_id, kwargs, limit):
    from evorl_deap.envs import DEFAULT_MAX_EPISODE_STEPS

    assert DEFAULT_MAX_EPISODE_STEPS == 1000
    env = make_env(env_id, seed=0, **kwargs)
    assert env.spec.max_episode_steps == limit
    env.reset(seed=0)
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, _ = env.step(0)  # CliffWalking: up, into the wall
        steps += 1
        done = terminated or truncated
    if env_id == "CliffWalking-v1":
        assert steps == limit
    venv = make_vec_env(env_id, 2, seed=0, **kwargs)
    venv.reset(seed=0)
    ended = np.zeros(2, dtype=bool)
    for _ in range(limit):
        _, _, terminated, truncated, _ = venv.step(np.zeros(2, dtype=np.int64))
        ended |= terminated | truncated
    assert ended.all()


def test_env_kwargs_reach_every_vector_backend():
    single = make_env("FrozenLake-v1", seed=0, is_slippery=False)
    venv = make_vec_env("FrozenLake-v1", 2, seed=0, is_slippery=False)
    venv.reset(seed=0)
    env_obs = [single.reset(seed=0)[0]]
    vec_obs = []
    for action in (2, 2, 1, 1):  # right, right, down, down: deterministic without slip
        env_obs.append(single.step(action)[0])
        vec_obs.append(venv.step(np.array([action, action]))[0])
    assert env_obs[1:] == [1, 2, 6, 10] and [int(o[0]) for o in vec_obs] == [1, 2, 6, 10]


@pytest.mark.parametrize(
    "env_id, kwargs, exc, match",
    [
        ("NoSuchEnv-v0", {}, ValueError, "unknown env id 'NoSuchEnv-v0'"),
        ("no_such_module:X-v0", {}, ValueError, "cannot import module 'no_such_module'"),
        ("CliffWalking-v1", {"max_episode_steps": 0}, ValueError,
         "max_episode_steps must be an integer >= 1; got 0"),
        ("CliffWalking-v1", {"max_episode_steps": 2.5}, ValueError, "got 2.5"),
    ],
)
def test_bad_env_ids_and_caps(env_id, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        make_env(env_id, **kwargs)


def test_module_ids_import_their_module():
    from evorl_deap.envs import env_spec
    from tests.envs_beyond.gridworld import MODULE_ID

    assert env_spec(MODULE_ID).id == "GridWorld-v0"
    env = make_env(MODULE_ID, 0.25, seed=0, size=3)
    assert env.spec.max_episode_steps == 1000 and env.spec.kwargs == {"size": 3}
    assert make_vec_env(MODULE_ID, 2, seed=0, size=3).single_observation_space.shape == (2,)
