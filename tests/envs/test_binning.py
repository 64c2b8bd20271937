import pickle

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


@pytest.mark.parametrize(
    "env_id, ndim, expected",
    [
        ("CartPole-v0", 4, 10),       # documented defaults win
        ("Acrobot-v1", 6, 6),
        ("MountainCar-v0", 2, 16),
        (None, 1, 10),                # others: 10, fewer past 100,000 cells
        ("FrozenLake-v1", 1, 10),
        (None, 5, 10),
        (None, 6, 6),
        ("LunarLander-v3", 8, 4),
        (None, 17, 2),                # never fewer than 2
    ],
)
def test_default_bins_table(env_id, ndim, expected):
    from evorl_deap.envs import default_bins

    assert default_bins(env_id, ndim) == expected


@given(st.integers(1, 40))
def test_default_bins_stay_under_the_cell_cap(ndim):
    from evorl_deap.envs import MAX_DEFAULT_CELLS, default_bins

    count = default_bins(None, ndim)
    assert 2 <= count <= 10
    assert count ** ndim <= MAX_DEFAULT_CELLS or count == 2
    assert count == 10 or (count + 1) ** ndim > MAX_DEFAULT_CELLS


def test_make_binning_uses_the_capped_default():
    box = spaces.Box(-1.0, 1.0, shape=(8,))
    assert make_binning(box).counts == (4,) * 8
    assert make_binning(box, bins=10).n_bins == 10 ** 8


@settings(max_examples=100, deadline=None)
@given(st.lists(st.lists(st.floats(allow_nan=True, allow_infinity=False, width=32),
                         min_size=3, max_size=3), min_size=1, max_size=20),
       st.sampled_from([np.float32, np.float64, np.int64]))
def test_batch_is_the_scalar_index_per_row_with_nan(rows, dtype):
    # NaN and values below a range go to cell 0, above it to the last cell, as index does.
    b = Binning((-1.0, -2.0, 0.0), (1.0, 2.0, 5.0), (3, 7, 5))
    obs = np.asarray(rows, dtype=np.float64)
    if dtype is np.int64:
        obs = np.clip(np.nan_to_num(obs), -100, 100)
    obs = obs.astype(dtype)
    assert b.index_batch(obs).tolist() == [b.index(row.astype(np.float64)) for row in obs]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_batch_puts_infinities_in_the_outermost_cells(dtype):
    b = Binning((-1.0, -2.0, 0.0), (1.0, 2.0, 5.0), (3, 7, 5))
    obs = np.array([[np.inf, np.inf, np.inf], [-np.inf, -np.inf, -np.inf],
                    [np.inf, -np.inf, np.nan]], dtype=dtype)
    assert b.index_batch(obs).tolist() == [b.n_bins - 1, 0, 2 * 35]


def test_index_batch_past_two_to_the_53_cells():
    # 2**60 cells: the flat index is an exact integer sum.
    b = Binning((0.0,) * 4, (1.0,) * 4, (2**15,) * 4)
    obs = np.array([[1.0, 1.0, 1.0, 1.0], [0.0, 0.0, 0.0, 2**-15 * 3.5]])
    assert b.index_batch(obs).tolist() == [2**60 - 1, 3]
    assert b.index_batch(obs).tolist() == [b.index(row) for row in obs]


def test_pickle_round_trip_rebuilds_the_derived_arrays():
    b = Binning((-1.0, 0.0), (1.0, 4.0), (4, 8))
    obs = np.array([[0.3, 3.9], [-2.0, 1.0]], dtype=np.float32)
    c = pickle.loads(pickle.dumps(b))
    assert c == b and c.index_batch(obs).tolist() == b.index_batch(obs).tolist()
    # A pickle holding only the fields (as older versions' derived arrays differ) loads too.
    bare = Binning.__new__(Binning)
    bare.__setstate__({"low": b.low, "high": b.high, "counts": b.counts})
    assert bare == b and bare.index_batch(obs).tolist() == b.index_batch(obs).tolist()
