import pickle

import numpy as np
import pytest
from gymnasium import spaces

from evorl_deap.learners import DQNLearner
from evorl_deap.learners.batched_nets import StackedDQN

OBS = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
ACT = spaces.Discrete(2)
SMALL = dict(hidden=(16, 8), batch_size=8, learning_starts=5, target_update_interval=7,
             buffer_size=40)


def close_states(a, b, rtol=2e-4, atol=2e-5):
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=rtol, atol=atol, err_msg=k)


@pytest.mark.parametrize("schedule, rewardless", [("age", "skip"), ("steps", "zero"),
                                                  ("constant", "skip")])
def test_stacked_members_follow_separate_agents(schedule, rewardless):
    """Interleaved acts, transitions (with gradient steps, target syncs and a full FIFO
    buffer) and episode ends: member i follows agent i to float rounding."""
    cfg = DQNLearner(epsilon_schedule=schedule, rewardless=rewardless, epsilon_decay_steps=50,
                     epsilon_decay_episodes=5.0, **SMALL)
    n = 3
    seeds = [10, 11, 12]
    agents = [cfg.build(OBS, ACT, seed=s) for s in seeds]
    inherited = agents[2].get_state()
    inherited = {k: v + 0.1 if k != "age" else np.array(3.0) for k, v in inherited.items()}
    agents[2].set_state(inherited)
    stacked = StackedDQN.build(cfg, OBS, ACT, [None, None, inherited], seeds)
    rng = np.random.default_rng(0)
    for step in range(100):
        members = np.flatnonzero(rng.random(n) < 0.8)
        if members.size == 0:
            continue
        obs = rng.uniform(-1, 1, (members.size, 3)).astype(np.float32)
        # Greedy actions are compared only where the Q-values are clearly apart (rounding).
        q = stacked.q_values(members, obs).numpy()
        clear = np.abs(q[:, 0] - q[:, 1]) > 1e-3
        got = stacked.act(members, obs, explore=True)
        want = np.array([agents[m].act(o, True) for m, o in zip(members.tolist(), obs)])
        assert (got == want)[clear].all()
        actions = want
        nxt = rng.uniform(-1, 1, (members.size, 3)).astype(np.float32)
        rew = rng.normal(size=members.size).astype(np.float32)
        disc = rng.uniform(0.5, 1, members.size).astype(np.float32)
        term = rng.random(members.size) < 0.2
        fb = rng.random(members.size) < 0.7
        stacked.observe(members, obs, actions, rew, nxt, disc, term, fb)
        for j, m in enumerate(members.tolist()):
            agents[m].observe(obs[j], int(actions[j]), float(rew[j]), nxt[j], float(disc[j]),
                              bool(term[j]), bool(fb[j]))
        if step % 20 == 19:
            stacked.end_episode(members)
            for m in members.tolist():
                agents[m].end_episode()
        for m in range(n):
            assert stacked.epsilon[m] == agents[m].epsilon
    assert (stacked.size == [a.stored for a in agents]).all()
    assert (stacked.size == cfg.buffer_size).any()  # the FIFO wrapped around
    for m in range(n):
        close_states(stacked.state(m), agents[m].get_state())
        assert float(stacked.state(m)["age"]) == agents[m].age
        # The target network follows the online one at the agent's sync points.
        np.testing.assert_allclose(stacked.target[m].numpy(), agents[m].stack.target[0].numpy(),
                                   rtol=2e-4, atol=2e-5)


def test_fresh_members_equal_fresh_agents_exactly():
    cfg = DQNLearner(**SMALL)
    stacked = StackedDQN.build(cfg, OBS, ACT, [None, None], [4, 5])
    for m, s in enumerate((4, 5)):
        want = cfg.build(OBS, ACT, seed=s).get_state()
        got = stacked.state(m)
        for k in want:
            assert np.array_equal(got[k], want[k]), k


def test_training_moves_only_members_that_train():
    cfg = DQNLearner(**SMALL)
    stacked = StackedDQN.build(cfg, OBS, ACT, [None, None], [0, 1])
    before = stacked.state(1)
    rng = np.random.default_rng(1)
    for _ in range(20):
        m = np.array([0])
        o = rng.uniform(-1, 1, (1, 3)).astype(np.float32)
        stacked.observe(m, o, np.array([1]), np.ones(1, np.float32), o, np.ones(1, np.float32),
                        np.zeros(1, bool), np.ones(1, bool))
    after = stacked.state(1)
    for k in before:
        assert np.array_equal(before[k], after[k])
    assert not np.array_equal(stacked.state(0)["q_net.0.weight"], before["q_net.0.weight"])


def test_state_round_trip_and_pickle():
    cfg = DQNLearner(**SMALL)
    stacked = StackedDQN.build(cfg, OBS, ACT, [None], [0])
    state = stacked.state(0)
    again = StackedDQN.build(cfg, OBS, ACT, [state], [0])
    for k in state:
        assert np.array_equal(again.state(0)[k], state[k])
    back = pickle.loads(pickle.dumps(stacked))
    assert np.array_equal(back.flat.numpy(), stacked.flat.numpy())


def test_bad_input():
    with pytest.raises(TypeError, match="config"):
        StackedDQN.build("dqn", OBS, ACT, [None], [0])
    with pytest.raises(ValueError, match="seeds"):
        StackedDQN.build(DQNLearner(**SMALL), OBS, ACT, [None, None], [0])
    with pytest.raises(ValueError, match="state keys"):
        StackedDQN.build(DQNLearner(**SMALL), OBS, ACT,
                         [{"q_net.0.weight": np.zeros((2, 2))}], [0])



def transitions(rng, k, action=None):
    """``k`` random transitions (one per row); ``action``: all of them take that action."""
    return (rng.uniform(-1, 1, (k, 3)).astype(np.float32),
            rng.integers(0, 2, k) if action is None else np.full(k, action),
            rng.normal(size=k).astype(np.float32), rng.uniform(-1, 1, (k, 3)).astype(np.float32),
            np.full(k, 0.9, np.float32), rng.random(k) < 0.2, rng.random(k) < 0.7)


def test_members_train_bit_for_bit_as_alone_whichever_members_train_together():
    """Consecutive members train on views of the stacked rows, others on copies written back:
    either way each member's learned state is exactly that of a stack of one fed the same
    transitions (minibatches of every size up to ``batch_size`` included)."""
    cfg = DQNLearner(**SMALL)
    seeds = [3, 4, 5, 6]
    stacked = StackedDQN.build(cfg, OBS, ACT, [None] * 4, seeds)
    alone = [StackedDQN.build(cfg, OBS, ACT, [None], [s]) for s in seeds]
    rng = np.random.default_rng(2)
    subsets = [[0, 1, 2, 3], [0, 2, 3], [1, 2], [3], [0, 3], [1, 2, 3]]
    for step in range(60):
        members = np.array(subsets[step % len(subsets)])
        batch = transitions(rng, members.size)
        stacked.observe(members, *batch)
        for j, m in enumerate(members.tolist()):
            alone[m].observe(np.array([0]), *(a[j:j + 1] for a in batch))
    assert (stacked.grad_steps == [a.grad_steps[0] for a in alone]).all()
    assert stacked.grad_steps.min() > cfg.batch_size  # past the growing minibatches
    for m, one in enumerate(alone):
        want, got = one.state(0), stacked.state(m)
        for k in want:
            assert np.array_equal(got[k], want[k]), k
        assert np.array_equal(stacked.target[m].numpy(), one.target[0].numpy())


def is_subnormal(x) -> np.ndarray:
    x = np.abs(np.asarray(x, dtype=np.float32))
    return (x > 0) & (x < np.finfo(np.float32).tiny)


def test_gradient_steps_flush_subnormal_moments_and_leave_the_flag_off():
    """A first moment that would decay into the subnormal floats (here: the inherited
    moments, 1e-39, of the output row of an action no stored transition took, whose gradient
    is exactly 0) becomes 0: the speed-up of flushing them. The row's weights are those of
    an unflushed step: the flushed moment's share of their update is below their rounding.
    The flag is off again after the step."""
    import torch

    cfg = DQNLearner(**dict(SMALL, learning_starts=0, gradient_steps=1))
    stacked = StackedDQN.build(cfg, OBS, ACT, [None], [0])
    state = stacked.state(0)
    state.update({k: np.full_like(v, 1e-39) for k, v in state.items()
                  if k.startswith("adam_m.")})
    state.update({k: np.full_like(v, 1.0) for k, v in state.items()
                  if k.startswith("adam_v.")})
    state["adam_step"] = np.array(10.0)
    assert is_subnormal(state["adam_m.q_net.4.bias"]).all()
    stacked.load(0, state)
    stacked.observe(np.array([0]), *transitions(np.random.default_rng(0), 1, action=0))
    got = stacked.state(0)
    # Action 1's output row (weights and bias) had a zero gradient: its moments are 0 now.
    assert (got["adam_m.q_net.4.bias"][1] == 0.0) and (got["adam_m.q_net.4.weight"][1] == 0).all()
    assert not any(is_subnormal(v).any() for k, v in got.items() if k.startswith("adam_m."))
    # Unflushed, that row's update would be lr * 0.9e-39 / (1 - 0.9**11) / (sqrt(v) + eps):
    # far below the rounding of the row's weights, which therefore did not move.
    assert np.array_equal(got["q_net.4.weight"][1], state["q_net.4.weight"][1])
    assert float(torch.tensor([1e-39]) * 1.0) != 0.0  # the flag is off again


def test_a_gradient_step_is_the_torch_expression_bit_for_bit():
    """The reference the training step's fused and in-place arithmetic must equal exactly:
    the batched forward, the backward of the mean Huber loss, the norm clip and Adam as
    plain torch expressions, on the minibatch the member's generator draws next."""
    import copy

    import torch

    cfg = DQNLearner(**dict(SMALL, learning_starts=0, gradient_steps=1, max_grad_norm=0.05))
    stacked = StackedDQN.build(cfg, OBS, ACT, [None], [9])
    rng = np.random.default_rng(4)
    for _ in range(30):
        stacked.observe(np.array([0]), *transitions(rng, 1))
    # Zero biases: their step is the update itself, whose last bits a weight's rounding hides.
    state = {k: np.zeros_like(v) if k.endswith("bias") and k.startswith("q_net") else v
             for k, v in stacked.state(0).items()}
    stacked.load(0, state)
    draws = copy.deepcopy(stacked.rngs[0])
    target = stacked.target[0].clone()
    stacked.observe(np.array([0]), *transitions(rng, 1))
    got = stacked.state(0)  # its replay rows are the buffer the minibatch came from, in order
    assert len(got["replay.action"]) < cfg.buffer_size

    replay = [got[f"replay.{f}"] for f in ("obs", "next_obs", "action", "reward", "discount",
                                           "terminated")]
    idx = draws.integers(0, len(replay[2]), size=cfg.batch_size)
    obs, nxt, act, rew, disc, term = (torch.from_numpy(np.ascontiguousarray(r[idx])[None])
                                      for r in replay)
    names = [n for j in (0, 2, 4) for n in (f"q_net.{j}.weight", f"q_net.{j}.bias")]

    def forward(leaves, x):
        for i in range(0, len(leaves), 2):
            x = torch.baddbmm(leaves[i + 1].unsqueeze(1), x, leaves[i].transpose(1, 2))
            x = torch.relu(x) if i < len(leaves) - 2 else x
        return x

    def rows(source, prefix=""):
        return torch.from_numpy(np.concatenate([source[prefix + n].reshape(-1)
                                                for n in names]))[None]

    cut = np.cumsum([0] + [state[n].size for n in names])
    t_leaves = [target[None, cut[i]:cut[i + 1]].reshape(1, *state[n].shape)
                for i, n in enumerate(names)]
    with torch.no_grad():
        goal = rew + disc * (1.0 - term) * forward(t_leaves, nxt).max(dim=2).values
    leaves = [torch.from_numpy(state[n].copy())[None].requires_grad_() for n in names]
    q = forward(leaves, obs).gather(2, act.unsqueeze(2)).squeeze(2)
    loss = torch.nn.functional.smooth_l1_loss(q, goal, reduction="none").mean(dim=1).sum()
    grad = torch.cat([g.reshape(1, -1) for g in torch.autograd.grad(loss, leaves)], dim=1)
    p, m, v = rows(state), rows(state, "adam_m."), rows(state, "adam_v.")
    steps = np.array([float(state["adam_step"]) + 1])
    clip = torch.clamp(cfg.max_grad_norm / (grad.pow(2).sum(dim=1, keepdim=True).sqrt() + 1e-6),
                       max=1.0)
    assert float(clip) < 1.0  # the clip is exercised
    grad = grad * clip
    step_size = torch.from_numpy(np.asarray(cfg.learning_rate / (1.0 - 0.9 ** steps))).float()
    bc2_sqrt = torch.from_numpy(np.sqrt(1.0 - 0.999 ** steps)).float()[:, None]
    m.lerp_(grad, 0.1)
    v.mul_(0.999).addcmul_(grad, grad, value=0.001)
    want = p - step_size[:, None] * (m / (v.sqrt() / bc2_sqrt).add_(1e-8))
    assert torch.equal(rows(got), want)
    assert torch.equal(rows(got, "adam_m."), m) and torch.equal(rows(got, "adam_v."), v)
