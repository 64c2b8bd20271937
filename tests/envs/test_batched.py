import pickle

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evorl_deap.envs import acrobot, cartpole, mountaincar
from evorl_deap.envs.acrobot import AcrobotVectorEnv
from evorl_deap.envs.mountaincar import MountainCarVectorEnv

from .reference import run_against_reference

CASES = [
    ("Acrobot-v1", AcrobotVectorEnv),
    ("MountainCar-v0", MountainCarVectorEnv),
]


@pytest.mark.parametrize("env_id, cls", CASES)
def test_thousand_random_trajectories_match_reference(env_id, cls):
    n, limit = 1000, 20
    ours = cls(n, max_episode_steps=limit)
    refs = [gym.make(env_id, max_episode_steps=limit) for _ in range(n)]
    obs, _ = ours.reset(seed=list(range(n)))
    for i, ref in enumerate(refs):
        np.testing.assert_array_equal(obs[i], ref.reset(seed=i)[0])
    counts = run_against_reference(ours, refs, 30, np.random.default_rng(1), atol=1e-9)
    assert counts["truncated"] == n and counts["autoreset"] == n


def _edge_states(env_id, n, rng):
    if env_id == "Acrobot-v1":
        # Near the goal height, with fast links that wrap angles and hit velocity bounds.
        return np.column_stack([
            rng.uniform(-np.pi, np.pi, n), rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-4 * np.pi, 4 * np.pi, n), rng.uniform(-9 * np.pi, 9 * np.pi, n),
        ])
    # Near the goal and near the left wall, at top speeds.
    pos = np.where(rng.random(n) < 0.5, rng.uniform(0.3, 0.6, n), rng.uniform(-1.2, -1.0, n))
    return np.column_stack([pos, rng.uniform(-0.07, 0.07, n)])


@pytest.mark.parametrize("env_id, cls", CASES)
def test_edge_states_copied_from_reference_match(env_id, cls):
    n = 200
    rng = np.random.default_rng(2)
    ours = cls(n)
    refs = [gym.make(env_id) for _ in range(n)]
    ours.reset(seed=list(range(n)))
    states = _edge_states(env_id, n, rng)
    for i, ref in enumerate(refs):
        ref.reset(seed=i)
        ref.unwrapped.state = states[i].copy()
    ours.state = states
    counts = run_against_reference(ours, refs, 40, rng, atol=1e-9)
    assert counts["terminated"] > 20 and counts["autoreset"] > 20


@pytest.mark.parametrize("env_id, cls", CASES)
def test_registered_truncation_limit(env_id, cls):
    limit = gym.spec(env_id).max_episode_steps
    ours = cls(3)
    ours.reset(seed=0)
    trunc_at = []
    for t in range(1, limit + 2):
        _, reward, term, trunc, _ = ours.step(np.ones(3, dtype=np.int64))
        if trunc.any():
            trunc_at.append(t)
    assert not term.any()
    assert trunc_at == [limit] and reward.tolist() == [0.0, 0.0, 0.0]  # last: autoreset step


@pytest.mark.parametrize("env_id, cls", CASES)
def test_int_seed_matches_sync_vector_env(env_id, cls):
    n, limit = 5, 12
    ours = cls(n, max_episode_steps=limit)
    sync = gym.make_vec(env_id, n, vectorization_mode="sync", max_episode_steps=limit)
    o1, _ = ours.reset(seed=42)
    o2, _ = sync.reset(seed=42)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(3)
    for _ in range(30):
        a = rng.integers(0, 3, n)
        r1, r2 = ours.step(a), sync.step(a)
        np.testing.assert_array_equal(r1[0], r2[0])
        for k in (1, 2, 3):
            assert r1[k].tolist() == r2[k].tolist()


@pytest.mark.parametrize("env_id, cls", CASES)
def test_row_trajectory_does_not_depend_on_batch_size(env_id, cls):
    small, big = cls(1, max_episode_steps=15), cls(4, max_episode_steps=15)
    o_small, _ = small.reset(seed=[9])
    o_big, _ = big.reset(seed=[1, 2, 9, 3])
    rng = np.random.default_rng(4)
    for _ in range(40):
        a = rng.integers(0, 3, 4)
        np.testing.assert_array_equal(o_small[0], o_big[2])
        o_small = small.step(a[2:3])[0]
        o_big = big.step(a)[0]


@pytest.mark.parametrize("env_id, cls", CASES)
def test_same_seed_same_trajectory_and_none_continues(env_id, cls):
    a, b = cls(6), cls(6)
    assert np.array_equal(a.reset(seed=3)[0], b.reset(seed=3)[0])
    assert not np.array_equal(a.reset()[0], a.reset(seed=3)[0])


def test_acrobot_pure_functions_match_reference_step_exactly():
    rng = np.random.default_rng(5)
    ref = gym.make("Acrobot-v1").unwrapped
    states = _edge_states("Acrobot-v1", 500, rng)
    actions = rng.integers(0, 3, 500)
    for variant in ("book", "nips"):
        ref.book_or_nips = variant
        new, term = acrobot.step_batch(states, actions, variant)
        for i in range(500):
            ref.state = states[i].copy()
            obs, _, r_term, _, _ = ref.step(int(actions[i]))
            assert np.array_equal(new[i], ref.state) and term[i] == r_term
            assert np.array_equal(acrobot.obs_batch(new[i:i + 1])[0], obs)
    assert np.array_equal(acrobot.terminal_batch(new), term)


def test_mountaincar_pure_functions_match_reference_step_exactly():
    rng = np.random.default_rng(6)
    ref = gym.make("MountainCar-v0").unwrapped
    states = _edge_states("MountainCar-v0", 500, rng)
    actions = rng.integers(0, 3, 500)
    new, term = mountaincar.step_batch(states, actions)
    for i in range(500):
        ref.state = states[i].copy()
        obs, _, r_term, _, _ = ref.step(int(actions[i]))
        assert np.array_equal(new[i], np.array(ref.state, dtype=np.float64))
        assert term[i] == r_term
        assert np.array_equal(mountaincar.obs_batch(new[i:i + 1])[0], obs)


@pytest.mark.parametrize("module", [acrobot, mountaincar])
def test_reset_batch_one_generator_equals_per_row_generators_of_reference(module):
    rows = module.reset_batch([np.random.default_rng(s) for s in (4, 5)])
    ids = {acrobot: "Acrobot-v1", mountaincar: "MountainCar-v0"}
    obs = module.obs_batch(rows)
    for row, o, s in zip(rows, obs, (4, 5)):
        ref = gym.make(ids[module]).unwrapped
        r_obs, _ = ref.reset(seed=s)
        assert np.array_equal(row, np.asarray(ref.state)) and np.array_equal(o, r_obs)
    one = module.reset_batch(np.random.default_rng(0), n=7)
    assert one.shape == (7, rows.shape[1])
    with pytest.raises(ValueError, match="n is required"):
        module.reset_batch(np.random.default_rng(0))


def test_reset_options_change_bounds():
    env = MountainCarVectorEnv(50)
    obs, _ = env.reset(seed=0, options={"low": -0.3, "high": -0.2})
    assert (obs[:, 0] >= -0.3).all() and (obs[:, 0] <= -0.2).all()


@pytest.mark.parametrize("cls", [AcrobotVectorEnv, MountainCarVectorEnv])
def test_pickled_env_continues_identically(cls):
    env = cls(8)
    env.reset(seed=11)
    env.step(np.zeros(8, dtype=np.int64))
    copy = pickle.loads(pickle.dumps(env))
    a = np.random.default_rng(0).integers(0, 3, (20, 8))
    for act in a:
        r1, r2 = env.step(act), copy.step(act)
        np.testing.assert_array_equal(r1[0], r2[0])


@pytest.mark.parametrize("cls", [AcrobotVectorEnv, MountainCarVectorEnv])
@pytest.mark.parametrize("num_envs", [0, -3, 2.5, True, "4"])
def test_bad_num_envs(cls, num_envs):
    with pytest.raises(ValueError, match="num_envs"):
        cls(num_envs)


@pytest.mark.parametrize("cls", [AcrobotVectorEnv, MountainCarVectorEnv])
def test_bad_actions_seeds_and_order(cls):
    env = cls(3)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(3, dtype=np.int64))
    env.reset(seed=0)
    for bad in (np.zeros(2, dtype=np.int64), np.array([0, 1, 3]), np.array([0, -1, 1]),
                np.zeros(3)):
        with pytest.raises(ValueError, match="actions"):
            env.step(bad)
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=-1)
    with pytest.raises(TypeError, match="seed"):
        env.reset(seed="x")
    with pytest.raises(ValueError, match="state"):
        env.state = np.zeros((2, 2))


def test_bad_book_or_nips():
    with pytest.raises(ValueError, match="book_or_nips"):
        AcrobotVectorEnv(2, book_or_nips="paper")


def test_full_length_acrobot_episodes_stay_exact():
    # The acrobot is chaotic: only operation-for-operation equal arithmetic survives 500 steps.
    n = 16
    ours = AcrobotVectorEnv(n)
    refs = [gym.make("Acrobot-v1") for _ in range(n)]
    ours.reset(seed=list(range(100, 100 + n)))
    for i, ref in enumerate(refs):
        ref.reset(seed=100 + i)
    counts = run_against_reference(ours, refs, 505, np.random.default_rng(7), atol=1e-9)
    assert counts["truncated"] + counts["terminated"] >= n


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       env_id=st.sampled_from(["Acrobot-v1", "MountainCar-v0", "CartPole-v1"]),
       actions=st.lists(st.integers(0, 2), min_size=1, max_size=120))
def test_row_physics_replays_a_seeded_reference_episode_bit_for_bit(seed, env_id, actions):
    # Each row its own seed and action sequence; states compared exactly (no tolerance).
    physics = {"Acrobot-v1": acrobot.AcrobotPhysics(),
               "MountainCar-v0": mountaincar.MountainCarPhysics(),
               "CartPole-v1": cartpole.CartPolePhysics()}[env_id]
    seeds = [seed, (seed + 1) % 2**32]
    refs = [gym.make(env_id).unwrapped for _ in seeds]
    cols, obs = physics.reset([np.random.default_rng(s) for s in seeds])
    plan = np.array([actions, actions[::-1]]).T % physics.n_actions
    for i, (ref, s) in enumerate(zip(refs, seeds)):
        assert np.array_equal(obs[i], ref.reset(seed=s)[0])
    done = np.zeros(len(seeds), dtype=bool)
    for step in plan:
        cols, term, obs = physics.step_cols(cols, step)
        for i, ref in enumerate(refs):
            if done[i]:
                continue
            r_obs, _, r_term, _, _ = ref.step(int(step[i]))
            assert np.array_equal(cols[:, i], np.asarray(ref.state, dtype=np.float64))
            assert np.array_equal(obs[i], r_obs) and term[i] == r_term
            done[i] = r_term


def test_acrobot_squares_as_the_reference_does_where_x_times_x_differs():
    # The reference squares with pow(); x * x is an ulp off for these velocities, and rk4
    # carries that into the state.
    rng = np.random.default_rng(8)
    pool = rng.uniform(-4 * np.pi, 4 * np.pi, 600_000)
    odd = pool[np.float_power(pool, 2.0) != pool * pool][:300]
    assert odd.size == 300
    states = np.column_stack([rng.uniform(-1, 1, 300), rng.uniform(-1, 1, 300), odd, odd[::-1]])
    actions = rng.integers(0, 3, 300)
    new, _ = acrobot.step_batch(states, actions)
    ref = gym.make("Acrobot-v1").unwrapped
    for i in range(300):
        ref.state = states[i].copy()
        ref.step(int(actions[i]))
        assert np.array_equal(new[i], ref.state)


@pytest.mark.parametrize("physics", [acrobot.AcrobotPhysics(), mountaincar.MountainCarPhysics(),
                                     cartpole.CartPolePhysics()])
def test_step_cols_takes_any_layout_and_integer_dtype_and_leaves_input_alone(physics):
    cols, _ = physics.vector_reset(3, 6)
    actions = np.array([0, 1, 2, 2, 1, 0]) % physics.n_actions
    want = physics.step_cols(cols, actions)
    before = cols.copy()
    strided = np.repeat(cols, 2, axis=1)[:, ::2]
    for c, a in ((np.asfortranarray(cols), actions.astype(np.int8)), (cols, list(actions)),
                 (strided, np.repeat(actions, 2)[::2].astype(np.int32))):
        got = physics.step_cols(c, a)
        for g, w in zip(got, want):
            assert np.array_equal(g, w) and g.dtype == w.dtype
    assert np.array_equal(cols, before)
    assert want[0].shape == cols.shape and want[2].dtype == np.float32
