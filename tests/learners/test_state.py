import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from evorl_deap.learners import (
    DQNLearner,
    Learner,
    PPOLearner,
    QLearner,
    average_states,
    load_state,
    perturb_state,
    save_state,
)

BOX = spaces.Box(-1.0, 1.0, (2,), np.float32)
CONFIGS = [QLearner(bins=3), DQNLearner(hidden=(5,)), PPOLearner(hidden=(5,))]


@pytest.mark.parametrize("cfg", CONFIGS, ids=["q", "dqn", "ppo"])
def test_save_load_round_trip_without_pickle(cfg, tmp_path):
    agent = cfg.build(BOX, spaces.Discrete(3), seed=0)
    assert isinstance(agent, Learner)
    state = cfg.perturb(agent.get_state(), np.random.default_rng(0), 0.5)
    path = tmp_path / "state.npz"
    save_state(path, state)
    loaded = load_state(path)
    assert set(loaded) == set(state)
    for k in state:
        np.testing.assert_array_equal(loaded[k], state[k])
        assert loaded[k].dtype == state[k].dtype
    other = cfg.build(BOX, spaces.Discrete(3), seed=1)
    other.set_state(loaded)
    for k, v in other.get_state().items():
        np.testing.assert_array_equal(v, state[k])


def test_save_rejects_object_arrays_and_load_never_unpickles(tmp_path):
    with pytest.raises(TypeError, match="numeric"):
        save_state(tmp_path / "x.npz", {"a": np.array([{"x": 1}], dtype=object)})
    with pytest.raises(TypeError, match="mapping"):
        save_state(tmp_path / "x.npz", [np.zeros(2)])
    np.savez(tmp_path / "evil.npz", a=np.array([{"x": 1}], dtype=object))
    with pytest.raises(ValueError, match="dtype object"):
        load_state(tmp_path / "evil.npz")


def test_dispatchers_use_the_config():
    cfg = QLearner(bins=3)
    s = cfg.build(BOX, spaces.Discrete(3)).get_state()
    s["visits"][0, 0] = 2.0
    s["q"][0, 0] = 4.0
    merged = average_states(cfg, [s, cfg.build(BOX, spaces.Discrete(3)).get_state()], "visits")
    assert merged["q"][0, 0] == 4.0
    assert perturb_state(cfg, s, np.random.default_rng(0), 0.0)["q"][0, 0] == 4.0


@settings(max_examples=30, deadline=None)
@given(
    hnp.arrays(np.float64, (3, 2), elements=st.floats(-1e3, 1e3)),
    hnp.arrays(np.float64, (3, 2), elements=st.floats(-1e3, 1e3)),
    st.floats(0, 100),
    st.floats(0, 100),
)
def test_mean_merge_is_elementwise_mean_and_symmetric(q1, q2, age1, age2):
    cfg = QLearner()
    a = {"q": q1, "visits": np.ones((3, 2)), "age": np.array(age1)}
    b = {"q": q2, "visits": np.zeros((3, 2)), "age": np.array(age2)}
    ab, ba = cfg.average([a, b]), cfg.average([b, a])
    np.testing.assert_allclose(ab["q"], (q1 + q2) / 2)
    np.testing.assert_allclose(ab["q"], ba["q"])
    assert float(ab["age"]) == pytest.approx((age1 + age2) / 2)
    np.testing.assert_allclose(ab["visits"], 0.5)


def test_average_rejects_mismatched_states():
    cfg = QLearner()
    a = {"q": np.zeros((2, 2)), "visits": np.zeros((2, 2)), "age": np.array(0.0)}
    with pytest.raises(ValueError, match=r"states\[1\]\['q'\] has shape"):
        cfg.average([a, {**a, "q": np.zeros((3, 2))}])
    with pytest.raises(ValueError, match="keys"):
        cfg.average([a, {"q": a["q"], "age": a["age"]}])
