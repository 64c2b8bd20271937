import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.envs.classic_control import CartPoleEnv
from hypothesis import given, settings
from hypothesis import strategies as st

from evorl_deap.envs import RewardlessStates, make_binning, make_env, make_mask

PAPER_IDS = ["CartPole-v0", "CartPole-v1", "Acrobot-v1", "MountainCar-v0"]


@pytest.mark.parametrize("fraction", [0.0, 0.1, 0.25, 0.3, 0.5, 1.0])
@pytest.mark.parametrize("bins", [1, 3, 7, 16])
@pytest.mark.parametrize("seed", [0, 1, 12345])
def test_exact_share_of_rewardless_bins(fraction, bins, seed):
    env = gym.make("MountainCar-v0")
    w = RewardlessStates(env, fraction, bins=bins, seed=seed)
    n = bins * bins
    assert w.mask.shape == (n,) and w.mask.dtype == np.bool_
    assert w.mask.sum() == round(fraction * n) == w.n_rewardless
    assert w.binning.n_bins == n and w.fraction == fraction


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 5000), st.floats(0, 1), st.integers(0, 2**32))
def test_make_mask_share_and_determinism(n_bins, fraction, seed):
    mask = make_mask(n_bins, fraction, seed)
    assert mask.sum() == round(fraction * n_bins)
    assert np.array_equal(mask, make_mask(n_bins, fraction, seed))


def test_same_seed_same_mask_different_seeds_different_masks():
    masks = [RewardlessStates(gym.make("CartPole-v1"), 0.3, seed=s).mask for s in range(5)]
    again = RewardlessStates(gym.make("CartPole-v1"), 0.3, seed=3).mask
    assert np.array_equal(masks[3], again)
    for i in range(5):
        for j in range(i + 1, 5):
            assert not np.array_equal(masks[i], masks[j])


@pytest.mark.parametrize("env_id", PAPER_IDS)
def test_wrapped_and_unwrapped_agree_except_on_rewardless_bins(env_id):
    wrapped = make_env(env_id, rewardless=0.4, seed=7)
    plain = gym.make(env_id)
    rng = np.random.default_rng(0)
    seen_rewardless = seen_rewarded = 0
    for episode in range(3):
        ow, iw = wrapped.reset(seed=100 + episode)
        op, _ = plain.reset(seed=100 + episode)
        assert np.array_equal(ow, op)
        assert iw["rewardless"] == bool(wrapped.mask[wrapped.binning.index(ow)])
        for _ in range(150):
            a = int(rng.integers(plain.action_space.n))
            ow, rw, tw, uw, info = wrapped.step(a)
            op, rp, tp, up, _ = plain.step(a)
            assert np.array_equal(ow, op) and tw == tp and uw == up
            expected = bool(wrapped.mask[wrapped.binning.index(op)])
            assert info["rewardless"] is expected
            assert info["true_reward"] == rp
            assert rw == (0.0 if expected else rp)
            seen_rewardless += expected
            seen_rewarded += not expected
            if tw or uw:
                break
    assert seen_rewardless > 0 and seen_rewarded > 0


def test_zero_fraction_is_the_true_reward_with_info_keys():
    w = make_env("CartPole-v1", 0.0, seed=1)
    w.reset()
    _, r, _, _, info = w.step(0)
    assert r == 1.0 and info["true_reward"] == 1.0 and info["rewardless"] is False
    assert info["bin"] == w.binning.index(w.unwrapped.state.astype("float32"))


def test_make_env_seed_seeds_first_reset_and_action_space_mask_seed_chooses_mask():
    a = make_env("Acrobot-v1", 0.3, seed=5)
    ref = gym.make("Acrobot-v1")
    assert np.array_equal(a.reset()[0], ref.reset(seed=5)[0])
    assert not np.array_equal(a.reset()[0], ref.reset(seed=5)[0])  # later resets continue
    b = make_env("Acrobot-v1", 0.3, seed=5)
    assert [b.action_space.sample() for _ in range(20)] == [
        a.action_space.sample() for _ in range(20)
    ]
    assert np.array_equal(a.mask, b.mask)
    c = make_env("Acrobot-v1", 0.3, seed=6, mask_seed=5)
    d = make_env("Acrobot-v1", 0.3, seed=5, mask_seed=6)
    assert np.array_equal(c.mask, a.mask) and not np.array_equal(d.mask, a.mask)


def test_is_rewardless_single_and_batch():
    w = make_env("MountainCar-v0", 0.5, seed=2)
    obs = np.random.default_rng(0).uniform(w.observation_space.low, w.observation_space.high,
                                           size=(200, 2)).astype(np.float32)
    batch = w.is_rewardless(obs)
    assert batch.shape == (200,) and batch.dtype == np.bool_
    assert batch.tolist() == [w.is_rewardless(o) for o in obs]
    assert isinstance(w.is_rewardless(obs[0]), bool)
    assert 0 < batch.sum() < 200
    with pytest.raises(ValueError, match="obs"):
        w.is_rewardless(obs[None])


class _Walk(gym.Env):
    """A Discrete-observation walk used to check that every state is its own bin."""

    observation_space = spaces.Discrete(6)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s = 0
        return self.s, {}

    def step(self, action):
        self.s = min(5, max(0, self.s + (1 if action else -1)))
        return self.s, 1.0, self.s == 5, False, {}


def test_discrete_observation_space_each_state_a_bin():
    w = RewardlessStates(_Walk(), 0.5, seed=0)
    assert w.binning.n_bins == 6 and w.mask.sum() == 3
    w.reset()
    for _ in range(5):
        s, r, _, _, info = w.step(1)
        assert info["rewardless"] == bool(w.mask[s]) and r == (0.0 if w.mask[s] else 1.0)
    assert w.is_rewardless(np.arange(6)).tolist() == w.mask.tolist()


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(fraction=-0.1), ValueError, "fraction"),
        (dict(fraction=1.5), ValueError, "fraction"),
        (dict(fraction=float("nan")), ValueError, "fraction"),
        (dict(fraction="0.3"), TypeError, "fraction"),
        (dict(fraction=0.3, bins=0), ValueError, "bins"),
        (dict(fraction=0.3, bins=(4, 0, 4, 4)), ValueError, "bins"),
        (dict(fraction=0.3, ranges=[(1.0, -1.0), None, None, None]), ValueError, "low < high"),
        (dict(fraction=0.3, ranges=[(1.0, 1.0), None, None, None]), ValueError, "low < high"),
    ],
)
def test_bad_input(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        RewardlessStates(gym.make("CartPole-v1"), **kwargs)


class _DictObs(gym.Env):
    observation_space = spaces.Dict({"a": spaces.Discrete(3)})
    action_space = spaces.Discrete(2)


class _TupleObs(gym.Env):
    observation_space = spaces.Tuple((spaces.Discrete(3), spaces.Discrete(2)))
    action_space = spaces.Discrete(2)


@pytest.mark.parametrize("env_cls", [_DictObs, _TupleObs])
def test_unbinnable_observation_spaces(env_cls):
    with pytest.raises(ValueError, match="observation_space"):
        RewardlessStates(env_cls(), 0.3)


def test_make_env_bad_rewardless():
    with pytest.raises(ValueError, match="rewardless"):
        make_env("CartPole-v1", rewardless=2.0)


def test_unbounded_env_needs_ranges():
    env = CartPoleEnv()  # no spec, so no documented default ranges
    with pytest.raises(ValueError, match="ranges"):
        RewardlessStates(env, 0.3)
    w = RewardlessStates(env, 0.3, ranges=[None, (-2.0, 2.0), None, (-3.0, 3.0)], bins=4)
    assert w.binning.low[1] == -2.0 and w.binning.high[3] == 3.0 and w.binning.n_bins == 256


def test_pickle_round_trip_of_mask_binning_and_wrapper():
    w = make_env("CartPole-v1", 0.3, seed=4)
    mask, binning = pickle.loads(pickle.dumps((w.mask, w.binning)))
    assert np.array_equal(mask, w.mask) and binning == w.binning
    obs = np.random.default_rng(1).normal(0, 1, (50, 4))
    assert np.array_equal(binning.index_batch(obs), w.binning.index_batch(obs))
    w2 = pickle.loads(pickle.dumps(w))
    assert np.array_equal(w2.mask, w.mask) and w2.binning == w.binning
    assert np.array_equal(w2.reset(seed=3)[0], w.reset(seed=3)[0])


def test_binning_matches_make_binning_defaults():
    w = make_env("Acrobot-v1", 0.1, seed=0)
    assert w.binning == make_binning(w.observation_space, env_id="Acrobot-v1")
    assert w.binning.n_bins == 6**6


# --- gymnasium conventions -------------------------------------------------------------------

# check_env's advice, not failures: it prefers the raw env, and CartPole declares infinite
# velocity bounds.
@pytest.mark.filterwarnings("ignore:.*(different from the unwrapped|This is probably too)")
@pytest.mark.parametrize("env_id", ["CartPole-v0", "Acrobot-v1", "MountainCar-v0",
                                    "FrozenLake-v1"])
def test_gymnasium_check_env_passes_and_spec_recreates_the_same_mask(env_id):
    from gymnasium.utils.env_checker import check_env

    env = make_env(env_id, 0.3, seed=5)
    check_env(env, skip_render_check=True)
    recorded = env.spec.additional_wrappers[-1]
    assert recorded.entry_point == "evorl_deap.envs.rewardless:RewardlessStates"
    assert recorded.kwargs == {"fraction": 0.3, "bins": None, "ranges": None, "seed": 5,
                               "reset_seed": 5}
    again = gym.make(env.spec)
    assert isinstance(again, RewardlessStates)
    np.testing.assert_array_equal(again.mask, env.mask)
    assert again.binning == env.binning and again.spec == env.spec
    first, _ = make_env(env_id, 0.3, seed=5).reset()
    np.testing.assert_array_equal(again.reset()[0], first)


def test_spec_recreates_bins_ranges_and_env_kwargs():
    env = make_env("FrozenLake-v1", 0.5, seed=2, mask_seed=9, bins=None, is_slippery=False,
                   max_episode_steps=7)
    again = gym.make(env.spec)
    assert again.spec.kwargs["is_slippery"] is False and again.spec.max_episode_steps == 7
    np.testing.assert_array_equal(again.mask, env.mask)
    assert again.n_rewardless == 8


class _Leaves(gym.Env):
    """Declares x in [0, 1] but walks to 0.5 * steps, past its bound from step 3 on."""

    observation_space = spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, dtype=np.float32), {}

    def step(self, action):
        self.t += 1
        return np.full(1, 0.5 * self.t, dtype=np.float32), 1.0, self.t >= 6, False, {}


def test_out_of_bounds_observations_are_clipped_for_binning_with_one_warning():
    import warnings

    from evorl_deap.envs import ObservationBoundsWarning

    seen = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        for _ in range(2):  # two envs, several episodes each: still one warning
            env = RewardlessStates(_Leaves(), 0.0, bins=4)
            for _ in range(3):
                env.reset()
                done = False
                while not done:
                    obs, reward, done, _, info = env.step(0)
                    seen.append((float(obs[0]), info["bin"]))
    bounds = [w for w in caught if issubclass(w.category, ObservationBoundsWarning)]
    assert len(bounds) == 1
    assert "clipped into the outermost bins" in str(bounds[0].message)
    # The learner sees the true value; only the bin is clipped.
    assert seen[:6] == [(0.5, 2), (1.0, 3), (1.5, 3), (2.0, 3), (2.5, 3), (3.0, 3)]


def test_vector_wrapper_warns_once_too():
    import warnings

    from gymnasium.vector import SyncVectorEnv

    from evorl_deap.envs import ObservationBoundsWarning, RewardlessVectorEnv

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        venv = RewardlessVectorEnv(SyncVectorEnv([_Leaves, _Leaves]), 0.0, bins=4)
        venv.reset(seed=0)
        for _ in range(8):
            obs, *_ = venv.step(np.zeros(2, dtype=np.int64))
    assert sum(issubclass(w.category, ObservationBoundsWarning) for w in caught) == 1


def test_a_mask_too_large_for_memory_is_refused_naming_bins():
    with pytest.raises(ValueError, match=r"bins=20 makes 64,000,000 bins.*fewer bins="):
        RewardlessStates(gym.make("Acrobot-v1"), 0.3, bins=20)
