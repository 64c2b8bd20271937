"""What a lineage inherits beyond the weights: replay rows, target network, Adam moments."""

import pickle

import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

from evorl_deap.evolution.operators import merge_learned
from evorl_deap.learners import DQNLearner, PPOLearner, load_state, save_state
from evorl_deap.learners.batched_nets import StackedDQN
from evorl_deap.learners.batched_ppo import StackedPPO
from evorl_deap.learners.state import merge_replays

OBS = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
ACT = spaces.Discrete(2)
ALL_DQN = dict(hidden=(8,), batch_size=4, buffer_size=30, inherit_buffer=12,
               inherit_target=True, inherit_optimizer=True, target_update_interval=5)


def feed(agent, rng, n, feedback_share=1.0):
    """``n`` random transitions into a scalar agent."""
    for _ in range(n):
        o = rng.uniform(-1, 1, 3).astype(np.float32)
        agent.observe(o, agent.act(o), float(rng.normal()), rng.uniform(-1, 1, 3),
                      float(rng.uniform(0.5, 1)), bool(rng.random() < 0.1),
                      bool(rng.random() < feedback_share))


def trained(cfg, seed, n=25):
    agent = cfg.build(OBS, ACT, seed=seed)
    feed(agent, np.random.default_rng(seed), n)
    agent.end_episode()
    return agent


def rows(n, start, dim=3):
    """A replay of ``n`` rows whose rewards number them ``start, start + 1, ...``."""
    return {"replay.obs": np.zeros((n, dim), np.float32),
            "replay.next_obs": np.zeros((n, dim), np.float32),
            "replay.action": np.zeros(n, np.int64),
            "replay.reward": np.arange(start, start + n, dtype=np.float32),
            "replay.discount": np.ones(n, np.float32),
            "replay.terminated": np.zeros(n, np.float32)}


# -- the replay merge ---------------------------------------------------------------------------

@pytest.mark.parametrize("n1, n2, bound, want", [
    # rows of parent 0 are numbered 0.., of parent 1 100..; oldest first in and out
    (3, 3, 6, [0, 100, 1, 101, 2, 102]),
    (3, 3, 4, [1, 101, 2, 102]),          # the newest of each, in turn
    (3, 3, 3, [1, 2, 102]),               # parent 0 goes first in each turn
    (1, 4, 4, [101, 102, 0, 103]),        # a short parent runs out, the other fills the bound
    (0, 2, 5, [100, 101]),
    (2, 2, 0, []),
])
def test_merge_takes_both_parents_newest_in_turn(n1, n2, bound, want):
    merged = merge_replays([rows(n1, 0), rows(n2, 100)], bound)
    assert merged["replay.reward"].tolist() == want
    assert all(len(v) == len(want) for v in merged.values())


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 20), st.integers(0, 20), st.integers(0, 45))
def test_merge_is_bounded_and_keeps_each_parents_order(n1, n2, bound):
    merged = merge_replays([rows(n1, 0), rows(n2, 100)], bound)["replay.reward"].tolist()
    assert len(merged) == min(bound, n1 + n2)
    from_0 = [r for r in merged if r < 100]
    from_1 = [r for r in merged if r >= 100]
    # Each parent contributes its newest rows, oldest first, and the two shares differ by at
    # most one unless a parent ran out.
    assert from_0 == list(range(n1 - len(from_0), n1))
    assert from_1 == list(range(100 + n2 - len(from_1), 100 + n2))
    if len(from_0) < n1 and len(from_1) < n2:
        assert abs(len(from_0) - len(from_1)) <= 1


def test_merge_rejects_states_with_other_replay_keys():
    a = rows(2, 0)
    b = {k: v for k, v in rows(2, 0).items() if k != "replay.reward"}
    with pytest.raises(ValueError, match="replay keys"):
        merge_replays([a, b], 4)


# -- DQN: what the learned state carries -------------------------------------------------------

def test_dqn_state_carries_the_newest_replay_rows_oldest_first():
    cfg = DQNLearner(**ALL_DQN)
    agent = cfg.build(OBS, ACT, seed=0)
    for i in range(40):  # the FIFO buffer of 30 wraps around
        o = np.full(3, i / 40, np.float32)
        agent.observe(o, i % 2, float(i), o, 1.0, False)
    state = agent.get_state()
    assert state["replay.reward"].tolist() == list(range(28, 40))
    assert state["replay.action"].dtype == np.int64
    child = cfg.build(OBS, ACT, seed=1)
    child.set_state(state)
    assert child.stored == 12
    np.testing.assert_array_equal(child.get_state()["replay.reward"], state["replay.reward"])


def test_dqn_inherits_target_and_adam_moments_exactly():
    cfg = DQNLearner(**ALL_DQN)
    parent = trained(cfg, 0, n=11)  # all rows inherited; the target lags one sync
    state = parent.get_state()
    assert float(state["adam_step"]) == parent.grad_steps > 0
    assert not np.allclose(state["target_net.0.weight"], state["q_net.0.weight"])
    child = cfg.build(OBS, ACT, seed=1)
    child.set_state(state)
    again = child.get_state()
    for k in state:
        np.testing.assert_array_equal(again[k], state[k], err_msg=k)
    # The next gradient step of parent and child is the same Adam step.
    o = np.zeros(3, np.float32)
    for agent in (parent, child):
        agent.stack.rngs[0] = np.random.default_rng(5)
        agent.observe(o, 0, 1.0, o, 1.0, False)
    np.testing.assert_allclose(parent.get_state()["q_net.0.weight"],
                               child.get_state()["q_net.0.weight"], rtol=1e-6)


def test_without_inheritance_options_the_state_is_weights_and_age():
    cfg = DQNLearner(hidden=(8,), inherit_buffer=0, inherit_optimizer=False)
    state = trained(cfg, 0).get_state()
    assert {k.split(".")[0] for k in state} == {"q_net", "age"}
    child = cfg.build(OBS, ACT, seed=1)
    child.set_state(state)
    assert child.stored == 0


def test_a_weights_only_state_loads_into_a_config_that_inherits_more():
    bare = trained(DQNLearner(hidden=(8,), inherit_buffer=0, inherit_optimizer=False),
                   0).get_state()
    agent = DQNLearner(**ALL_DQN).build(OBS, ACT, seed=1)
    agent.set_state(bare)
    assert agent.stored == 0
    state = agent.get_state()
    np.testing.assert_array_equal(state["target_net.0.weight"], bare["q_net.0.weight"])
    assert float(state["adam_step"]) == 0.0


@pytest.mark.parametrize("cfg", [DQNLearner(**ALL_DQN),
                                 PPOLearner(hidden=(8,), n_steps=8, batch_size=4, n_epochs=2,
                                            inherit_optimizer=True)], ids=["dqn", "ppo"])
def test_mate_averages_perturb_leaves_all_but_weights_and_files_round_trip(cfg, tmp_path):
    a, b = trained(cfg, 0).get_state(), trained(cfg, 1, n=30).get_state()
    merged = cfg.average([a, b])
    assert set(merged) == set(a)
    via_mate = merge_learned([a, None, b], cfg)  # what the mate gives both children
    for k in merged:
        np.testing.assert_array_equal(via_mate[k], merged[k], err_msg=k)
    for k in a:
        if k.startswith("replay."):
            continue
        np.testing.assert_allclose(merged[k], (a[k].astype(np.float64) + b[k]) / 2, rtol=1e-6,
                                   err_msg=k)
    if isinstance(cfg, DQNLearner):
        assert len(merged["replay.reward"]) == cfg.inherit_buffer
        pool = set(a["replay.reward"].tolist()) | set(b["replay.reward"].tolist())
        assert set(merged["replay.reward"].tolist()) <= pool
    noisy = cfg.perturb(merged, np.random.default_rng(0), 1.0)
    for k in merged:
        changed = not np.array_equal(noisy[k], merged[k])
        assert changed == k.startswith(cfg.LEARNABLE), k
    path = tmp_path / "child.npz"
    save_state(path, noisy)
    loaded = load_state(path)
    live = cfg.build(OBS, ACT, seed=3)
    live.set_state(loaded)
    back = pickle.loads(pickle.dumps(live)).get_state()
    assert set(back) == set(noisy)
    for k in noisy:
        np.testing.assert_array_equal(back[k], noisy[k].astype(back[k].dtype), err_msg=k)


# -- scalar and stacked agree -------------------------------------------------------------------

def close_states(a, b, rtol=2e-4, atol=2e-5):
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=rtol, atol=atol, err_msg=k)


@pytest.mark.parametrize("options", [
    dict(inherit_buffer=12, inherit_target=True, inherit_optimizer=True),
    dict(inherit_buffer=12),
    dict(inherit_buffer=0, inherit_optimizer=True),
])
def test_stacked_dqn_members_with_inherited_state_follow_agents(options):
    cfg = DQNLearner(hidden=(8,), batch_size=4, buffer_size=30, target_update_interval=5,
                     **options)
    inherited = cfg.average([trained(cfg, 0).get_state(), trained(cfg, 1).get_state()])
    seeds = [7, 8]
    agents = [cfg.build(OBS, ACT, seed=s) for s in seeds]
    agents[1].set_state(inherited)
    stacked = StackedDQN.build(cfg, OBS, ACT, [None, inherited], seeds)
    close_states(stacked.state(1), agents[1].get_state(), rtol=0, atol=0)
    rng = np.random.default_rng(2)
    members = np.array([0, 1])
    for _ in range(30):
        obs = rng.uniform(-1, 1, (2, 3)).astype(np.float32)
        actions = rng.integers(0, 2, 2)
        nxt = rng.uniform(-1, 1, (2, 3)).astype(np.float32)
        rew = rng.normal(size=2).astype(np.float32)
        disc = np.ones(2, np.float32)
        term = rng.random(2) < 0.1
        fb = rng.random(2) < 0.7
        stacked.observe(members, obs, actions, rew, nxt, disc, term, fb)
        for m in range(2):
            agents[m].observe(obs[m], int(actions[m]), float(rew[m]), nxt[m], 1.0,
                              bool(term[m]), bool(fb[m]))
    for m in range(2):
        assert stacked.grad_steps[m] == agents[m].grad_steps > 0
        assert stacked.size[m] == agents[m].stored
        close_states(stacked.state(m), agents[m].get_state())


def test_stacked_ppo_members_with_inherited_moments_follow_agents():
    cfg = PPOLearner(hidden=(8,), n_steps=8, batch_size=4, n_epochs=2, inherit_optimizer=True)
    inherited = trained(cfg, 0).get_state()
    assert float(inherited["adam_step"]) > 0
    agent = cfg.build(OBS, ACT, seed=4)
    agent.set_state(inherited)
    stacked = StackedPPO.build(cfg, OBS, ACT, [inherited], [4])
    close_states(stacked.state(0), agent.get_state(), rtol=0, atol=0)
    rng = np.random.default_rng(3)
    for _ in range(20):
        o = rng.uniform(-1, 1, (1, 3)).astype(np.float32)
        a = stacked.act(np.array([0]), o)
        assert int(a[0]) == agent.act(o[0])
        r = rng.normal(size=1).astype(np.float32)
        stacked.observe(np.array([0]), o, a, r, o, np.ones(1, np.float32), np.zeros(1, bool),
                        np.ones(1, bool))
        agent.observe(o[0], int(a[0]), float(r[0]), o[0], 1.0, False)
    stacked.finish(np.array([0]))
    agent.finish()
    assert stacked.grad_steps[0] == agent.grad_steps > 0
    close_states(stacked.state(0), agent.get_state())


# -- gradient steps -------------------------------------------------------------------------

@pytest.mark.parametrize("learning_starts, gradient_steps, want", [
    (0, 1, 10), (0, 4, 40), (3, 2, 14), (10, 3, 0),
])
def test_dqn_counts_gradient_steps_from_the_first_stored_transition(learning_starts,
                                                                    gradient_steps, want):
    cfg = DQNLearner(hidden=(8,), batch_size=32, learning_starts=learning_starts,
                     gradient_steps=gradient_steps)
    agent = cfg.build(OBS, ACT, seed=0)
    feed(agent, np.random.default_rng(0), 10)
    assert agent.transitions == 10
    assert agent.grad_steps == want


def test_an_inherited_buffer_trains_a_learner_whose_transitions_are_all_rewardless():
    cfg = DQNLearner(hidden=(8,), inherit_buffer=100)
    fresh = cfg.build(OBS, ACT, seed=0)
    feed(fresh, np.random.default_rng(0), 5, feedback_share=0.0)
    assert fresh.grad_steps == 0 and fresh.stored == 0
    heir = cfg.build(OBS, ACT, seed=0)
    heir.set_state(trained(cfg, 1).get_state())
    feed(heir, np.random.default_rng(0), 5, feedback_share=0.0)
    assert heir.grad_steps == 5 * cfg.gradient_steps


# -- bad option values ----------------------------------------------------------------------

@pytest.mark.parametrize("kind, field, value, error, match", [
    (DQNLearner, "inherit_buffer", -1, ValueError, r"inherit_buffer must be an int >= 0; got -1"),
    (DQNLearner, "inherit_buffer", 2.5, ValueError, r"inherit_buffer must be an int >= 0"),
    (DQNLearner, "inherit_target", "yes", TypeError, r"inherit_target must be True or False"),
    (DQNLearner, "inherit_optimizer", 1, TypeError, r"inherit_optimizer must be True or False"),
    (PPOLearner, "inherit_optimizer", None, TypeError, r"inherit_optimizer must be True or"),
    (DQNLearner, "learning_starts", -1, ValueError, r"learning_starts must be an int >= 0"),
])
def test_bad_option_values_name_the_option(kind, field, value, error, match):
    with pytest.raises(error, match=match):
        kind(**{field: value})


def test_bad_inherited_states_name_the_problem():
    cfg = DQNLearner(**ALL_DQN)
    state = trained(cfg, 0).get_state()
    agent = cfg.build(OBS, ACT, seed=1)
    partial = {k: v for k, v in state.items() if k != "adam_step"}
    with pytest.raises(ValueError, match=r"adam arrays are partly present.*adam_step"):
        agent.set_state(partial)
    with pytest.raises(ValueError, match=r"replay arrays are partly present.*replay.reward"):
        agent.set_state({k: v for k, v in state.items() if k != "replay.reward"})
    bad = dict(state, **{"replay.action": np.full(12, 5, np.int64)})
    with pytest.raises(ValueError, match=r"replay.action'\] must hold actions in \[0, 2\)"):
        agent.set_state(bad)
    bad = dict(state, **{"replay.obs": np.zeros((12, 4), np.float32)})
    with pytest.raises(ValueError, match=r"replay.obs'\] has shape \(12, 4\).*\(12, 3\)"):
        agent.set_state(bad)
    bad = dict(state, **{"adam_v.q_net.0.weight": -np.ones((8, 3), np.float32)})
    with pytest.raises(ValueError, match=r"adam_v.q_net.0.weight'\] must be finite and >= 0"):
        agent.set_state(bad)
    with pytest.raises(ValueError, match=r"unexpected \[.*'replay.obs'"):
        DQNLearner(hidden=(8,), inherit_buffer=0).build(OBS, ACT).set_state(state)
    with pytest.raises(ValueError, match=r"replay.action'\] must hold actions"):
        StackedDQN.build(cfg, OBS, ACT, [dict(state, **{"replay.action":
                                                        np.full(12, -1, np.int64)})], [0])
