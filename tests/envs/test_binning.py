import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

from evorl_deap.envs.binning import Binning, make_binning


def test_cartpole_defaults_use_documented_ranges():
    env = gym.make("CartPole-v1")
    b = make_binning(env.observation_space, env_id="CartPole-v1")
    assert b.counts == (10, 10, 10, 10)
    assert b.low[1] == -3.0 and b.high[3] == 3.5
    assert b.n_bins == 10_000


def test_index_is_c_order_and_clips():
    b = Binning((0.0, 0.0), (1.0, 2.0), (2, 4))
    assert b.index([0.1, 0.1]) == 0
    assert b.index([0.6, 0.1]) == 4
    assert b.index([0.6, 1.9]) == 7
    assert b.index([-5.0, 99.0]) == 3
    assert b.index_batch(np.array([[0.6, 1.9], [-5.0, 99.0]])).tolist() == [7, 3]


def test_discrete_space_each_state_is_a_bin():
    b = make_binning(spaces.Discrete(5, start=2))
    assert b.n_bins == 5 and b.index(4) == 2
    assert b.index_batch(np.array([2, 6])).tolist() == [0, 4]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-10, 10, allow_nan=False), min_size=3, max_size=3))
def test_scalar_and_batch_agree(x):
    b = Binning((-1.0, -2.0, 0.0), (1.0, 2.0, 5.0), (3, 7, 5))
    obs = np.asarray(x, dtype=np.float32)
    assert b.index(obs) == b.index_batch(obs[None])[0]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(bins=0), "bins"),
        (dict(bins=(3, 3)), "bins"),
        (dict(ranges=[(1.0, 0.0), None, None, None]), "low < high"),
        (dict(ranges=None), "unbounded"),
    ],
)
def test_bad_input(kwargs, match):
    unbounded = "ranges" in kwargs and kwargs["ranges"] is None
    space = spaces.Box(-np.inf if unbounded else -1, np.inf if unbounded else 1, shape=(4,))
    with pytest.raises(ValueError, match=match):
        make_binning(space, **kwargs)


def test_unbinnable_space():
    with pytest.raises(ValueError, match="Box or Discrete"):
        make_binning(spaces.Tuple((spaces.Discrete(2), spaces.Discrete(3))))
