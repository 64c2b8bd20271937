"""GymRows replays seeded gymnasium envs exactly: one instance per stream, streams continuing."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evorl_deap.envs import (
    CartPolePhysics,
    GymRows,
    env_rows,
    gym_rows,
    make_env,
    make_vec_env,
)

CASES = {  # env id, gym.make keywords, episodes played back to back
    "FrozenLake-v1": ({"is_slippery": True}, 3),
    "LunarLander-v3": ({"max_episode_steps": 40}, 2),
}


def scripted(seed: int, n_actions: int, length: int) -> list[int]:
    return np.random.default_rng(seed + 7).integers(n_actions, size=length).tolist()


def env_episodes(env_id, kwargs, seed, episodes, actions):
    """One env seeded once by ``make_env(seed=...)``, its stream continuing."""
    env = make_env(env_id, 0.3, seed=seed, mask_seed=2, **kwargs)
    out, k = [], 0
    for _ in range(episodes):
        obs, _ = env.reset()
        trace = [np.asarray(obs).tolist()]
        while True:
            obs, reward, term, trunc, info = env.step(actions[k % len(actions)])
            k += 1
            trace.append((np.asarray(obs).tolist(), float(info["true_reward"]), bool(term)))
            if term or trunc:
                break
        out.append(trace)
    env.close()
    return out


def row_episodes(rows: GymRows, seed, episodes, actions):
    rng = np.random.default_rng(seed)
    out, k = [], 0
    for _ in range(episodes):
        cols, obs = rows.reset([rng])
        trace = [obs[0].reshape(-1).tolist() if not rows.discrete else int(obs[0, 0])]
        t = 0
        while True:
            cols, term, obs, reward = rows.step(cols, np.array([actions[k % len(actions)]]))
            k += 1
            t += 1
            o = int(obs[0, 0]) if rows.discrete else obs[0].reshape(-1).tolist()
            trace.append((o, float(reward[0]), bool(term[0])))
            if term[0] or t >= rows.max_steps:
                break
        out.append(trace)
    return out


@pytest.mark.parametrize("env_id", sorted(CASES))
@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_a_row_replays_one_env_seeded_once(env_id, seed):
    kwargs, episodes = CASES[env_id]
    rows = gym_rows(env_id, 0.3, mask_seed=2, **kwargs)
    actions = scripted(seed, rows.action_space.n, 64)
    try:
        assert row_episodes(rows, seed, episodes, actions) == \
            env_episodes(env_id, kwargs, seed, episodes, actions)
    finally:
        rows.close()


@pytest.mark.parametrize("env_id", sorted(CASES))
@settings(max_examples=5, deadline=None)
@given(seed=st.integers(0, 2**31))
def test_vector_reset_and_steps_equal_make_vec_env(env_id, seed):
    kwargs, _ = CASES[env_id]
    n = 3
    rows = gym_rows(env_id, **kwargs)
    venv = make_vec_env(env_id, n, seed=seed, **kwargs)
    try:
        cols, obs = rows.vector_reset(seed, n)
        vobs, _ = venv.reset(seed=seed)
        alive = np.ones(n, dtype=bool)
        for k in range(rows.max_steps):
            assert np.array_equal(obs.reshape(n, -1)[alive], np.asarray(vobs).reshape(n, -1)[alive])
            actions = np.array(scripted(seed + k, rows.action_space.n, n))
            cols, term, obs, reward = rows.step(cols, actions)
            vobs, _, vterm, vtrunc, info = venv.step(actions)
            assert np.array_equal(reward[alive], np.asarray(info["true_reward"])[alive])
            assert np.array_equal(term[alive], np.asarray(vterm)[alive])
            alive &= ~(np.asarray(vterm) | np.asarray(vtrunc))
            if not alive.any():
                break
    finally:
        rows.close()
        venv.close()


def test_an_ended_row_is_not_stepped_again_until_reset():
    rows = gym_rows("FrozenLake-v1", is_slippery=False)
    cols, obs = rows.reset([np.random.default_rng(0)])
    for a in (1, 1, 2, 1, 2, 2):  # down, down, right, down, right, right: the goal
        cols, term, obs, reward = rows.step(cols, np.array([a]))
    assert term[0] and reward[0] == 1.0 and obs[0, 0] == 15
    cols, term, obs, reward = rows.step(cols, np.array([0]))
    assert term[0] and reward[0] == 0.0 and obs[0, 0] == 15
    rows.close()


def test_shapes_spaces_and_the_observation_check():
    rows = gym_rows("LunarLander-v3")
    cols, obs = rows.vector_reset(1, 4)
    assert cols.shape == (1, 4) and obs.shape == (4, 8) and rows.max_steps == 1000
    assert rows.mask.shape == (rows.binning.n_bins,)
    bad = obs.copy()
    bad[2, 3] = np.nan
    with pytest.raises(ValueError, match=r"a NaN observation during maturity: \[.*nan"):
        rows.check(bad, "maturity")
    bad[2, 3] = np.inf
    with pytest.raises(ValueError, match="an infinite observation during infancy"):
        rows.check(bad, "infancy")
    rows.check(obs, "infancy")
    rows.close()
    lake = gym_rows("FrozenLake-v1")
    assert lake.discrete and lake.reset([np.random.default_rng(3)])[1].shape == (1, 1)
    lake.close()


@pytest.mark.parametrize("env_id, env_kwargs, kind, max_steps, checked", [
    ("CartPole-v0", None, CartPolePhysics, 200, False),  # row physics: nothing to check
    ("CartPole-v0", {"max_episode_steps": 50}, GymRows, 50, True),  # a gym.make keyword
    ("FrozenLake-v1", {"is_slippery": False}, GymRows, 100, False),  # Discrete observations
    ("LunarLander-v3", None, GymRows, 1000, True),  # no row physics
])
def test_env_rows_chooses_row_physics_or_gymnasium(env_id, env_kwargs, kind, max_steps,
                                                   checked):
    rows, steps, check = env_rows(env_id, env_kwargs, rewardless=0.3, mask_seed=1)
    try:
        assert isinstance(rows, kind) and steps == max_steps and (check is not None) == checked
        if isinstance(rows, GymRows):
            assert rows.mask.mean() == pytest.approx(0.3, abs=0.05)
    finally:
        if hasattr(rows, "close"):
            rows.close()
