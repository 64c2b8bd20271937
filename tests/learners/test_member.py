"""A live learner is member 0 of a stack of one (``StackMember``): its one-row face, pickling,
saved states and errors."""

import inspect
import pickle
from dataclasses import fields

import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

from evorl_deap.envs.binning import make_binning
from evorl_deap.learners import (
    DQNLearner,
    Learner,
    PPOLearner,
    QLearner,
    StackedDQN,
    StackedPPO,
    StackedQ,
    StackMember,
    load_state,
    save_state,
)

BOX = spaces.Box(-1.0, 1.0, (2,), np.float32)
ACT = spaces.Discrete(3)
BINNING = make_binning(BOX, bins=3)
CONFIGS = [QLearner(epsilon_schedule="constant", epsilon=0.5),
           DQNLearner(hidden=(8,), batch_size=4, epsilon_schedule="constant", epsilon=0.5),
           PPOLearner(hidden=(8,), n_steps=6, batch_size=3, n_epochs=2)]
IDS = ["q", "dqn", "ppo"]


def build(cfg, seed=0):
    return cfg.build(BOX, ACT, seed=seed, binning=BINNING)


def play(live, rng, steps=30):
    """Acts and transitions on random observations; the actions taken."""
    actions = []
    obs = rng.uniform(-1, 1, 2).astype(np.float32)
    for t in range(steps):
        a = live.act(obs, True)
        actions.append(a)
        nxt = rng.uniform(-1, 1, 2).astype(np.float32)
        live.observe(obs, a, float(rng.normal()), nxt, 0.9, bool(t % 7 == 6), bool(t % 5))
        if t % 7 == 6:
            live.end_episode()
        obs = nxt
    return actions


def same_states(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k]), k


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_build_is_a_stack_of_one(cfg):
    live = build(cfg, seed=4)
    assert isinstance(live, StackMember) and live.stack.n_actions == 3
    assert isinstance(live.stack, {QLearner: StackedQ, DQNLearner: StackedDQN,
                                   PPOLearner: StackedPPO}[type(cfg)])
    assert live.config is cfg and live.age == 0.0 and type(live.age) is float


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), rewardless=st.sampled_from(["skip", "zero"]),
       epsilon=st.sampled_from([0.0, 0.4, 1.0]))
def test_tabular_one_row_face_equals_the_batched_rows(seed, rewardless, epsilon):
    """act_one / observe_one (plain floats) and act / observe on one row give the same
    actions, draws and tables, bit for bit."""
    cfg = QLearner(epsilon_schedule="constant", epsilon=epsilon, rewardless=rewardless)
    rng = np.random.default_rng(seed)
    state = {"q": rng.normal(size=(9, 3)), "visits": np.zeros((9, 3)), "age": np.array(1.0)}
    one = StackedQ.build(cfg, BOX, ACT, [state], [seed], binning=BINNING)
    rows = StackedQ.build(cfg, BOX, ACT, [None, state], [seed + 1, seed], binning=BINNING)
    m = np.array([1])
    for _ in range(40):
        c, nc, a = (int(x) for x in rng.integers(0, [9, 9, 3]))
        r, d = float(rng.normal()), float(rng.uniform(0.5, 1.0))
        term, fb = bool(rng.random() < 0.3), bool(rng.random() < 0.7)
        assert one.act_one(0, c, True) == int(rows.act(m, np.array([c]), True)[0])
        one.observe_one(0, c, a, r, nc, d, term, fb)
        rows.observe(m, np.array([c]), np.array([a]), np.array([r]), np.array([nc]),
                     np.array([d]), np.array([term]), np.array([fb]))
    same_states(one.state(0), rows.state(1))


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_a_pickled_learner_continues_exactly_as_the_original(cfg):
    live = build(cfg, seed=2)
    play(live, np.random.default_rng(0))
    copy = pickle.loads(pickle.dumps(live))
    assert play(copy, np.random.default_rng(1)) == play(live, np.random.default_rng(1))
    copy.finish()
    live.finish()
    same_states(copy.get_state(), live.get_state())
    if hasattr(live.stack, "steps"):
        assert copy.transitions == live.transitions


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_a_saved_state_loads_into_a_fresh_learner(cfg, tmp_path):
    live = build(cfg, seed=3)
    play(live, np.random.default_rng(5))
    live.finish()
    state = live.get_state()
    save_state(tmp_path / "s.npz", state)
    fresh = build(cfg, seed=9)
    fresh.set_state(load_state(tmp_path / "s.npz", like=fresh.get_state()))
    same_states(fresh.get_state(), state)
    obs = np.random.default_rng(6).uniform(-1, 1, (20, 2)).astype(np.float32)
    assert fresh.act_batch(obs).tolist() == live.act_batch(obs).tolist()
    assert [fresh.act(o, False) for o in obs] == live.act_batch(obs).tolist()


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_a_stack_member_equals_the_stack_of_one_built_with_its_state(cfg):
    """Member 1 of a stack of three follows ``config.build`` + ``set_state`` exactly while
    acting (the networks train only after these few transitions, see the batched tests)."""
    donor = build(cfg, seed=1)
    play(donor, np.random.default_rng(2), steps=3)
    state = donor.get_state()
    kind = type(donor.stack)
    extra = {"binning": BINNING} if kind is StackedQ else {}
    stack = kind.build(cfg, BOX, ACT, [None, state, None], [5, 6, 7], **extra)
    live = build(cfg, seed=6)
    live.set_state(state)
    same_states(stack.state(1), live.get_state())
    obs = np.random.default_rng(3).uniform(-1, 1, (25, 2)).astype(np.float32)
    keys = stack.keys(obs)
    got = [int(stack.act(np.array([1]), keys[j:j + 1], True)[0]) for j in range(len(obs))]
    assert got == [live.act(o, True) for o in obs]


def test_per_member_attributes_read_the_member():
    live = build(QLearner(epsilon_schedule="age", epsilon_decay_episodes=4.0))
    live.end_episode()
    assert live.age == 1.0 and live.epsilon == pytest.approx(1.0 - 0.95 / 4)
    assert live.q.shape == (9, 3) and live.binning is live.stack.binning
    dqn = build(CONFIGS[1])
    assert (dqn.stored, dqn.transitions, dqn.grad_steps) == (0, 0, 0)
    ppo = build(CONFIGS[2])
    assert (ppo.updates, ppo.buffered, ppo.ent_coef) == (0, 0, 0.0)


def test_bad_input_is_one_clear_error():
    live = build(CONFIGS[0])
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        live.nope  # noqa: B018
    with pytest.raises(ValueError, match=r"state\['q'\] has shape \(2, 3\); this learner "
                                          r"expects \(9, 3\)"):
        live.set_state({"q": np.zeros((2, 3)), "visits": np.zeros((2, 3)), "age": 0.0})
    with pytest.raises(ValueError, match="state keys do not match: missing \\['age'\\]"):
        build(CONFIGS[1]).set_state({k: v for k, v in build(CONFIGS[1]).get_state().items()
                                     if k != "age"})
    with pytest.raises(ValueError, match="members must be in \\[0, 1\\)"):
        build(CONFIGS[2]).stack.act(np.array([1]), np.zeros((1, 2), np.float32))


def test_config_fields_keep_their_order():
    """A run's checkpoint fingerprint is the ``repr`` of its settings, learner config
    included, so the configs' fields keep their order (the shared ones first)."""
    shared = ["gamma", "learning_rate", "rewardless", "perturb_sigma"]
    epsilon = ["epsilon_schedule", "epsilon", "epsilon_start", "epsilon_end",
               "epsilon_decay_episodes"]
    assert [f.name for f in fields(QLearner)] == [
        *shared, "q_init", *epsilon, "bins", "ranges", "max_table_entries"]
    assert [f.name for f in fields(DQNLearner)] == [
        *shared, "hidden", "weight_init", "batch_size", "buffer_size", "learning_starts",
        "train_freq", "gradient_steps", "target_update_interval", "max_grad_norm", *epsilon,
        "epsilon_decay_steps", "obs_encoding", "num_threads", "inherit_buffer",
        "inherit_target", "inherit_optimizer"]
    assert [f.name for f in fields(PPOLearner)] == [
        *shared, "gae_lambda", "hidden", "n_steps", "batch_size", "n_epochs", "clip_range",
        "vf_coef", "max_grad_norm", "normalize_advantage", "anneal_steps", "entropy_schedule",
        "ent_coef", "ent_coef_start", "ent_coef_end", "ent_decay_episodes", "obs_encoding",
        "num_threads", "inherit_optimizer"]


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_perturb_changes_the_learnable_arrays_only_and_needs_some(cfg):
    state = build(cfg).get_state()
    noisy = cfg.perturb(state, np.random.default_rng(0), 1.0)
    changed = [k for k in state if not np.array_equal(noisy[k], state[k])]
    assert changed and all(k.startswith(cfg.LEARNABLE) for k in changed)
    with pytest.raises(ValueError, match=r"state has no key starting with \[.+\]; keys are "
                                          r"\['age'\]"):
        cfg.perturb({"age": np.array(1.0)}, np.random.default_rng(0), 0.5)


def test_a_stack_member_is_a_learner_documented_by_the_protocol():
    live = build(CONFIGS[0])
    assert isinstance(live, Learner)
    for name in ("act", "act_batch", "observe", "end_episode", "finish", "get_state",
                 "set_state"):
        assert inspect.getdoc(getattr(live, name)) == inspect.getdoc(getattr(Learner, name))


def test_a_dqn_gradient_step_is_torch_adam_on_one_network():
    """An independent reference: one training step of a stack of one equals the Huber loss,
    ``clip_grad_norm_`` and ``torch.optim.Adam`` on a torch network loaded from the learned
    state (weights, target, moments, replay rows), on the minibatch the member's generator
    draws next."""
    import copy

    import torch
    from torch import nn

    cfg = DQNLearner(hidden=(8,), batch_size=4, gradient_steps=1, target_update_interval=1000,
                     inherit_target=True, buffer_size=50, inherit_buffer=50, max_grad_norm=0.5)
    live = cfg.build(BOX, ACT, seed=0)
    play(live, np.random.default_rng(7), steps=10)
    state = live.get_state()
    rng = copy.deepcopy(live.stack.rngs[0])
    o, o2 = np.float32([0.1, -0.2]), np.float32([0.3, 0.4])
    live.observe(o, 2, 0.5, o2, 0.9, False)

    rows = {k: np.asarray(state[f"replay.{k}"]) for k in ("obs", "next_obs", "action", "reward",
                                                          "discount", "terminated")}
    for k, v in zip(rows, (o, o2, 2, 0.5, 0.9, 0.0)):
        rows[k] = np.concatenate([rows[k], np.asarray([v], dtype=rows[k].dtype)])
    idx = rng.integers(0, len(rows["action"]), size=4)

    def net(prefix):
        m = nn.Sequential(nn.Linear(2, 8), nn.ReLU(), nn.Linear(8, 3))
        with torch.no_grad():
            for j in (0, 2):
                m[j].weight.copy_(torch.from_numpy(state[f"{prefix}.{j}.weight"]))
                m[j].bias.copy_(torch.from_numpy(state[f"{prefix}.{j}.bias"]))
        return m

    online, target = net("q_net"), net("target_net")
    opt = torch.optim.Adam(online.parameters(), lr=cfg.learning_rate)
    for j, p in zip((0, 0, 2, 2), online.parameters()):
        part = "weight" if p.ndim == 2 else "bias"
        opt.state[p] = {"step": torch.tensor(float(state["adam_step"])),
                        "exp_avg": torch.from_numpy(state[f"adam_m.q_net.{j}.{part}"].copy()),
                        "exp_avg_sq": torch.from_numpy(state[f"adam_v.q_net.{j}.{part}"].copy())}
    t = {k: torch.from_numpy(v[idx]) for k, v in rows.items()}
    with torch.no_grad():
        goal = t["reward"] + t["discount"] * (1 - t["terminated"]) * target(
            t["next_obs"]).max(dim=1).values
    q = online(t["obs"]).gather(1, t["action"][:, None]).squeeze(1)
    nn.functional.smooth_l1_loss(q, goal).backward()
    nn.utils.clip_grad_norm_(online.parameters(), cfg.max_grad_norm)
    opt.step()
    got = live.get_state()
    for j in (0, 2):
        np.testing.assert_allclose(got[f"q_net.{j}.weight"], online[j].weight.detach().numpy(),
                                   rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(got[f"q_net.{j}.bias"], online[j].bias.detach().numpy(),
                                   rtol=1e-5, atol=1e-6)
    assert float(got["adam_step"]) == float(state["adam_step"]) + 1


def test_a_ppo_update_is_gae_clipped_loss_and_torch_adam_on_two_networks():
    """An independent reference for one PPO update (one epoch, one minibatch): GAE over the
    semi-MDP discounts with a chain break at a termination, the clipped objective with
    normalised advantages, ``clip_grad_norm_`` over both networks and ``torch.optim.Adam``."""
    import torch
    from torch import nn

    cfg = PPOLearner(hidden=(8,), n_steps=6, batch_size=6, n_epochs=1, gae_lambda=0.9)
    live = cfg.build(BOX, ACT, seed=3)
    state = live.get_state()
    rng = np.random.default_rng(4)
    obs = rng.uniform(-1, 1, (6, 2)).astype(np.float32)
    nxt = rng.uniform(-1, 1, (6, 2)).astype(np.float32)
    act = np.array([0, 2, 1, 1, 0, 2])
    rew = rng.normal(size=6).astype(np.float32)
    disc = np.float32([0.98, 0.9, 0.98, 0.8, 0.98, 0.98])
    term = np.array([False, False, True, False, False, False])
    for j in range(6):
        live.observe(obs[j], int(act[j]), float(rew[j]), nxt[j], float(disc[j]), bool(term[j]))
    assert live.updates == 1

    def net(prefix, out):
        m = nn.Sequential(nn.Linear(2, 8), nn.Tanh(), nn.Linear(8, out))
        with torch.no_grad():
            for j in (0, 2):
                m[j].weight.copy_(torch.from_numpy(state[f"{prefix}.{j}.weight"]))
                m[j].bias.copy_(torch.from_numpy(state[f"{prefix}.{j}.bias"]))
        return m

    actor, critic = net("actor", 3), net("critic", 1)
    o, a = torch.from_numpy(obs), torch.from_numpy(act)
    with torch.no_grad():
        v = critic(o).squeeze(1).numpy()
        nv = critic(torch.from_numpy(nxt)).squeeze(1).numpy()
        old_logp = torch.log_softmax(actor(o), dim=1).gather(1, a[:, None]).squeeze(1)
    delta = rew + disc * (1 - term) * nv - v
    brk = term.astype(np.float32)
    brk[-1] = 1.0
    adv, running = np.zeros(6, np.float32), np.float32(0.0)
    for t in range(5, -1, -1):
        running = delta[t] + disc[t] * np.float32(cfg.gae_lambda) * (1 - brk[t]) * running
        adv[t] = running
    returns = torch.from_numpy(adv + v)
    norm = torch.from_numpy((adv - adv.mean()) / (adv.std(ddof=1) + 1e-8))
    params = [*actor.parameters(), *critic.parameters()]
    opt = torch.optim.Adam(params, lr=cfg.learning_rate, eps=1e-5)
    ratio = torch.exp(torch.log_softmax(actor(o), dim=1).gather(1, a[:, None]).squeeze(1)
                      - old_logp)
    pg = -torch.min(ratio * norm, torch.clamp(ratio, 0.8, 1.2) * norm).mean()
    loss = pg + cfg.vf_coef * nn.functional.mse_loss(critic(o).squeeze(1), returns)
    loss.backward()
    nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
    opt.step()
    got = live.get_state()
    for prefix, m in (("actor", actor), ("critic", critic)):
        for j in (0, 2):
            np.testing.assert_allclose(got[f"{prefix}.{j}.weight"], m[j].weight.detach().numpy(),
                                       rtol=1e-4, atol=1e-6)
            np.testing.assert_allclose(got[f"{prefix}.{j}.bias"], m[j].bias.detach().numpy(),
                                       rtol=1e-4, atol=1e-6)
