"""The row-physics interface: each env's RowPhysics against gymnasium's reference env."""

import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evorl_deap.envs import (
    BATCHED_ENV_IDS,
    AcrobotPhysics,
    AcrobotVectorEnv,
    CartPolePhysics,
    CartPoleVectorEnv,
    MountainCarPhysics,
    MountainCarVectorEnv,
    RowPhysics,
    cartpole,
    make_binning,
    make_vec_env,
    row_physics,
)

CLASSES = {"CartPole-v0": CartPolePhysics, "CartPole-v1": CartPolePhysics,
           "Acrobot-v1": AcrobotPhysics, "MountainCar-v0": MountainCarPhysics}


def _reference(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return gym.make(env_id)


@pytest.mark.parametrize("env_id", BATCHED_ENV_IDS)
def test_row_physics_replays_seeded_reference_episodes(env_id):
    physics = row_physics(env_id)
    assert type(physics) is CLASSES[env_id]
    n, steps = 8, 60
    refs = [_reference(env_id) for _ in range(n)]
    ref_obs = np.array([ref.reset(seed=100 + i)[0] for i, ref in enumerate(refs)])
    cols, obs = physics.reset([np.random.default_rng(100 + i) for i in range(n)])
    assert np.array_equal(obs, ref_obs) and cols.shape[1] == n
    alive = np.ones(n, dtype=bool)
    rng = np.random.default_rng(0)
    for _ in range(steps):
        actions = rng.integers(0, physics.n_actions, n)
        cols, terminated, obs, reward = physics.step(cols, actions)
        for i in np.flatnonzero(alive):
            r_obs, r_rew, r_term, _, _ = refs[i].step(int(actions[i]))
            assert np.array_equal(obs[i], r_obs)
            assert reward[i] == r_rew and terminated[i] == r_term
            alive[i] = not r_term


@pytest.mark.parametrize("env_id", BATCHED_ENV_IDS)
def test_vector_reset_is_make_vec_env_reset(env_id):
    physics = row_physics(env_id)
    _, obs = physics.vector_reset(7, 5)
    vec = make_vec_env(env_id, 5)
    expected, _ = vec.reset(seed=7)
    vec.close()
    assert np.array_equal(obs, expected)


def test_bounds_default_and_override():
    physics = MountainCarPhysics()
    assert physics.bounds(None, None) == physics.default_bounds
    assert physics.bounds(-0.5, None) == (-0.5, physics.default_bounds[1])
    rows = physics.reset_rows([np.random.default_rng(0)], -0.45, -0.44)
    assert -0.45 <= rows[0, 0] < -0.44 and rows[0, 1] == 0.0


@pytest.mark.parametrize("vector_cls, physics_cls", [
    (CartPoleVectorEnv, CartPolePhysics), (AcrobotVectorEnv, AcrobotPhysics),
    (MountainCarVectorEnv, MountainCarPhysics),
])
def test_vector_envs_compose_their_row_physics(vector_cls, physics_cls):
    env = vector_cls(3)
    assert type(env.physics) is physics_cls and isinstance(env.physics, RowPhysics)
    assert env.single_observation_space == env.physics.observation_space
    assert env.single_action_space.n == env.physics.n_actions


@pytest.mark.parametrize("env_id", BATCHED_ENV_IDS)
def test_row_physics_pickle_round_trip(env_id):
    physics = row_physics(env_id)
    cols, _ = physics.reset([np.random.default_rng(3)])
    actions = np.array([1])
    copy = pickle.loads(pickle.dumps(physics))
    for a, b in zip(physics.step(cols, actions), copy.step(cols, actions)):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("env_id", ["LunarLander-v3", "FrozenLake-v1", "", None])
def test_row_physics_bad_id(env_id):
    with pytest.raises(ValueError, match=r"env_id must be one of .*CartPole-v0.*got"):
        row_physics(env_id)


def test_base_class_names_what_is_missing():
    with pytest.raises(NotImplementedError):
        RowPhysics().reset_rows([np.random.default_rng(0)])


_FLOATS = st.floats(-3.0, 3.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.tuples(_FLOATS, _FLOATS, _FLOATS, _FLOATS), st.integers(0, 1))
def test_step_row_on_floats_is_the_batched_step(state, action):
    force = cartpole.FORCE_MAG if action == 1 else -cartpole.FORCE_MAG
    *row, terminated = cartpole.step_row(*state, force)
    batch, batch_terminated = cartpole.step_batch(np.array([state]), np.array([action]))
    assert row == batch[0].tolist()
    assert isinstance(terminated, bool) and terminated == bool(batch_terminated[0])
    assert cartpole.observe_row(*row) == tuple(cartpole.obs_batch(batch)[0].tolist())


def test_step_row_with_numpy_functions_on_columns():
    cols = np.random.default_rng(1).uniform(-0.2, 0.2, (4, 50))
    force = np.where(np.arange(50) % 2 == 1, cartpole.FORCE_MAG, -cartpole.FORCE_MAG)
    *out, terminated = cartpole.step_row(*cols, force, np.cos, np.sin)
    for j in range(50):
        *row, t = cartpole.step_row(*cols[:, j].tolist(), float(force[j]), math.cos, math.sin)
        assert row == [float(v[j]) for v in out] and t == bool(terminated[j])


_CARTPOLE_BINNING = make_binning(_reference("CartPole-v1").observation_space,
                                 env_id="CartPole-v1")


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-5.0, 5.0) | st.just(float("nan")), min_size=4, max_size=4))
def test_binning_faces_agree(values):
    obs = np.array(values, dtype=np.float32)
    plain = tuple(obs.tolist())
    cell = _CARTPOLE_BINNING.index_values(plain)
    assert cell == _CARTPOLE_BINNING.index(obs)
    assert cell == int(_CARTPOLE_BINNING.index_batch(obs[None, :])[0])
