"""Deep Q-learning (DQN): an MLP Q-network, a replay buffer, a target network, Huber loss, Adam.

Training follows the semi-MDP protocol: each stored transition keeps its own discount
(``gamma**k``), and the target is ``r + discount * max_a Q_target(s', a)`` unless terminated.
The counters ``train_freq``, ``gradient_steps``, ``learning_starts`` and
``target_update_interval`` count the learner's own transitions (``observe`` calls), like
Stable-Baselines3 counts env steps, so the rl-zoo settings can be passed unchanged.

The one idea: an Evo-RL infancy is short (10 episodes, about 100 to 2,000 learner
transitions, fewer where rewardless transitions are skipped), and a lineage lives for many
infancies. So the defaults learn from the first stored transition (a minibatch is at most the
transitions stored), take several gradient steps per transition, refresh the target network
several times per infancy, and a child inherits more than its parents' online weights: their
averaged Adam moments, the most recent part of their replay buffers (merged from both
parents, bounded), and optionally the target network. Everything inherited is part of the
learned state: a flat dict of arrays that the mate merges, the mutation perturbs (the online
weights only), and ``save_state`` writes. ``docs/rl-settings.rst`` gives each setting's
reason and measurements.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from evorl_deap.envs.binning import Binning
from evorl_deap.learners._torch import (
    INITS,
    ActsThroughViews,
    ObsEncoder,
    forward_np,
    load_net,
    make_mlp,
    net_shapes,
    net_state,
    numpy_views,
    torch_generator,
)
from evorl_deap.learners.base import (
    NetStateMerging,
    adam_state_arrays,
    check_bool,
    check_choice,
    check_common,
    check_int,
    check_positive,
    check_unit,
    discrete_actions,
    load_adam_state,
    split_optional,
)
from evorl_deap.learners.schedule import linear_by_age, scheduled_value

__all__ = ["DQNAgent", "DQNLearner", "REPLAY_FIELDS"]

DQN_SCHEDULES = ("constant", "age", "steps")
#: The replay buffer's arrays in a learned state, as ``"replay.<field>"`` (one row each).
REPLAY_FIELDS = ("obs", "next_obs", "action", "reward", "discount", "terminated")


@dataclass(frozen=True)
class DQNLearner(NetStateMerging):
    """Configuration of a DQN learner (build a live one with :meth:`build`).

    The defaults fit an Evo-RL infancy (see the module docstring): gradient steps from the
    first stored transition on (minibatches of ``min(batch_size, stored)``), ``gradient_steps``
    per transition, a target copy every ``target_update_interval`` transitions, and a child
    that inherits its parents' averaged weights and Adam moments and the newest
    ``inherit_buffer`` transitions of their replay buffers (the target network can be
    inherited too: ``inherit_target``). The rl-zoo CartPole-v1 settings are
    ``DQNLearner(learning_rate=2.3e-3, hidden=(256, 256), buffer_size=100_000,
    learning_starts=1000, target_update_interval=10, train_freq=256, gradient_steps=128,
    epsilon_schedule="steps", epsilon_end=0.04, epsilon_decay_steps=8000, inherit_buffer=0,
    inherit_optimizer=False)``.
    """

    WEIGHT_PREFIXES = ("q_net.",)

    #: Discount per environment step.
    gamma: float = 0.99
    #: Adam step size.
    learning_rate: float = 1e-3
    #: Hidden layer sizes of the Q-network (ReLU).
    hidden: tuple[int, ...] = (64, 64)
    #: ``"orthogonal"``: orthogonal weights, gain sqrt(2), zero biases; ``"uniform"``:
    #: PyTorch's ``nn.Linear`` initialisation (SB3's and CleanRL's DQN). Orthogonal learned
    #: faster in short infancies; with the zoo's long runs the two were within seed noise
    #: (``benchmarks/rl_only.py`` uses "uniform").
    weight_init: str = "orthogonal"
    #: Transitions per gradient step; while fewer are stored, the minibatch is all of them
    #: (sampled with replacement, as always).
    batch_size: int = 32
    #: Replay buffer capacity (transitions; FIFO).
    buffer_size: int = 50_000
    #: Transitions seen before the first gradient step (0: from the first stored one).
    learning_starts: int = 0
    #: Train every this many transitions.
    train_freq: int = 1
    #: Gradient steps each time training runs.
    gradient_steps: int = 4
    #: Copy the online weights to the target network every this many transitions.
    target_update_interval: int = 20
    #: Gradient-norm clip.
    max_grad_norm: float = 10.0
    #: ``"age"``: epsilon decays with lineage age (episodes); ``"steps"``: with this learner's
    #: own transitions (SB3's exploration_fraction * total steps; not inherited);
    #: ``"constant"``: fixed ``epsilon``.
    epsilon_schedule: str = "age"
    #: Epsilon of the ``"constant"`` schedule (ours; the paper states no epsilon).
    epsilon: float = 0.1
    #: Epsilon at the schedule's start.
    epsilon_start: float = 1.0
    #: Epsilon at and after the schedule's end.
    epsilon_end: float = 0.05
    #: Episodes of lineage age over which epsilon decays (``"age"``).
    epsilon_decay_episodes: float = 100.0
    #: Transitions over which epsilon decays (``"steps"``).
    epsilon_decay_steps: int = 10_000
    #: ``"skip"``: transitions without feedback are not stored; ``"zero"``: stored with reward 0.
    rewardless: str = "skip"
    #: ``"auto"``: one-hot for a Discrete observation space, flattened for a Box;
    #: ``"one_hot"`` requires a Discrete space, ``"none"`` a Box.
    obs_encoding: str = "auto"
    #: Default standard deviation of :meth:`perturb`'s noise on the weights.
    perturb_sigma: float = 0.02
    #: torch intra-op threads, set at build (two workers on two cores must not fight).
    num_threads: int = 1
    #: The most recent stored transitions a child inherits (bounded by ``buffer_size``; the
    #: mate interleaves both parents' newest transitions up to this bound); 0: a fresh buffer
    #: every infancy.
    inherit_buffer: int = 2_000
    #: Inherit the target network's weights (else it starts as a copy of the online network).
    inherit_target: bool = False
    #: Inherit Adam's first and second moments and step count (else a fresh optimizer).
    inherit_optimizer: bool = True

    def __post_init__(self) -> None:
        check_common(self)
        check_positive("learning_rate", self.learning_rate)
        check_choice("epsilon_schedule", self.epsilon_schedule, DQN_SCHEDULES)
        check_choice("weight_init", self.weight_init, INITS)
        for name in ("epsilon", "epsilon_start", "epsilon_end"):
            check_unit(name, getattr(self, name))
        check_positive("epsilon_decay_episodes", self.epsilon_decay_episodes, allow_zero=True)
        check_positive("max_grad_norm", self.max_grad_norm)
        for name in ("batch_size", "buffer_size", "train_freq", "gradient_steps",
                     "target_update_interval"):
            check_int(name, getattr(self, name), 1)
        for name in ("learning_starts", "epsilon_decay_steps", "inherit_buffer"):
            check_int(name, getattr(self, name), 0)
        for name in ("inherit_target", "inherit_optimizer"):
            check_bool(name, getattr(self, name))
        _check_hidden(self.hidden)

    @property
    def inherited_replay(self) -> int:
        """How many transitions a learned state carries at most."""
        return min(self.inherit_buffer, self.buffer_size)

    def build(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        *,
        seed: int | None = None,
        binning: Binning | None = None,
        env_id: str | None = None,
    ) -> DQNAgent:
        """A live learner for these spaces (``binning`` and ``env_id`` are accepted and unused).

        :param seed: seeds the learner's numpy and torch generators.
        """
        n_actions = discrete_actions(action_space, "DQNLearner")
        encoder = ObsEncoder(observation_space, self.obs_encoding, "DQNLearner")
        return DQNAgent(self, encoder, n_actions, seed)


def _check_hidden(hidden) -> None:
    if not isinstance(hidden, tuple) or not all(
        isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in hidden
    ):
        raise ValueError(f"hidden must be a tuple of ints >= 1; got {hidden!r}")


def replay_keys() -> list[str]:
    """The learned-state keys of an inherited replay buffer."""
    return [f"replay.{f}" for f in REPLAY_FIELDS]


def check_replay(state: Mapping[str, np.ndarray], dim: int, n_actions: int
                 ) -> dict[str, np.ndarray] | None:
    """The ``replay.*`` arrays of ``state`` checked (one row per transition, all alike) and
    cast to the buffer's dtypes; ``None`` if ``state`` has none.

    :raises ValueError: if only some are present, or their shapes or actions do not fit.
    """
    keys = replay_keys()
    present = [k for k in keys if k in state]
    if not present:
        return None
    if len(present) != len(keys):
        raise ValueError(f"state has replay keys {present}; a replay buffer needs all of {keys}")
    n = np.shape(state["replay.action"])[:1]
    shapes = {"replay.obs": (*n, dim), "replay.next_obs": (*n, dim)}
    out = {}
    for key in keys:
        arr = np.asarray(state[key])
        want = shapes.get(key, n)
        if arr.shape != want:
            raise ValueError(f"state[{key!r}] has shape {arr.shape}; this learner expects {want}")
        out[key] = arr
    act = out["replay.action"]
    if act.size and (act.min() < 0 or act.max() >= n_actions
                     or not np.array_equal(act, np.round(act))):
        raise ValueError(f"state['replay.action'] must hold actions in [0, {n_actions})")
    return {
        "obs": out["replay.obs"].astype(np.float32),
        "next_obs": out["replay.next_obs"].astype(np.float32),
        "action": out["replay.action"].astype(np.int64),
        "reward": out["replay.reward"].astype(np.float32),
        "discount": out["replay.discount"].astype(np.float32),
        "terminated": out["replay.terminated"].astype(np.float32),
    }


class DQNAgent(ActsThroughViews):
    """A live DQN learner; see :class:`DQNLearner` for the settings.

    :attr:`grad_steps` counts the gradient steps this live learner took (since it was built:
    one infancy in Evo-RL); it is not part of the learned state.
    """

    ACTING_NET = "q_net"

    def __init__(self, config: DQNLearner, encoder: ObsEncoder, n_actions: int, seed):
        torch.set_num_threads(config.num_threads)
        self.config = config
        self.encoder = encoder
        self.n_actions = n_actions
        self._rng = np.random.default_rng(seed)
        gen = torch_generator(seed, self._rng)
        dim = encoder.dim
        self.q_net = make_mlp(dim, config.hidden, n_actions, "relu", gen, 1.0, config.weight_init)
        self.target_net = make_mlp(dim, config.hidden, n_actions, "relu", gen, 1.0,
                                   config.weight_init)
        self.target_net.load_state_dict(self.q_net.state_dict())
        self.optimizer = torch.optim.Adam(self.q_net.parameters(), lr=config.learning_rate)
        self._views = numpy_views(self.q_net)
        cap = config.buffer_size
        self._obs = np.zeros((cap, dim), dtype=np.float32)
        self._next = np.zeros((cap, dim), dtype=np.float32)
        self._act = np.zeros(cap, dtype=np.int64)
        self._rew = np.zeros(cap, dtype=np.float32)
        self._disc = np.zeros(cap, dtype=np.float32)
        self._term = np.zeros(cap, dtype=np.float32)
        self._size = 0
        self._pos = 0
        self._steps = 0
        self._age = 0.0
        #: Gradient steps taken since this learner was built.
        self.grad_steps = 0
        self._update_epsilon()

    @property
    def epsilon(self) -> float:
        """The current exploration rate."""
        return self._eps

    @property
    def age(self) -> float:
        """Lineage age: infancy episodes trained by this state's ancestors and itself."""
        return self._age

    @property
    def transitions(self) -> int:
        """Transitions observed since this learner was built (skipped ones included)."""
        return self._steps

    @property
    def stored(self) -> int:
        """Transitions in the replay buffer (inherited ones included)."""
        return self._size

    def _update_epsilon(self) -> None:
        c = self.config
        if c.epsilon_schedule == "steps":
            self._eps = linear_by_age(
                self._steps, c.epsilon_start, c.epsilon_end, c.epsilon_decay_steps
            )
        else:
            self._eps = scheduled_value(
                c.epsilon_schedule, c.epsilon, self._age, c.epsilon_start, c.epsilon_end,
                c.epsilon_decay_episodes,
            )

    def act(self, obs, explore: bool = True) -> int:
        if explore and self._rng.random() < self._eps:
            return int(self._rng.random() * self.n_actions)
        return int(forward_np(self._views, self.encoder.encode(obs), True).argmax())

    def act_batch(self, obs2d: np.ndarray) -> np.ndarray:
        x = self.encoder.encode_batch(obs2d)
        return forward_np(self._views, x, True).argmax(axis=1).astype(np.int64)

    def observe(self, obs, action, reward, next_obs, discount, terminated, feedback=True) -> None:
        c = self.config
        self._steps += 1
        if c.epsilon_schedule == "steps":
            self._update_epsilon()
        if feedback or c.rewardless == "zero":
            i = self._pos
            self._obs[i] = self.encoder.encode(obs)
            self._next[i] = self.encoder.encode(next_obs)
            self._act[i] = int(action)
            self._rew[i] = reward
            self._disc[i] = discount
            self._term[i] = 1.0 if terminated else 0.0
            self._pos = (i + 1) % c.buffer_size
            self._size = min(self._size + 1, c.buffer_size)
        if self._steps > c.learning_starts and self._steps % c.train_freq == 0 and self._size:
            for _ in range(c.gradient_steps):
                self._train_step()
        if self._steps % c.target_update_interval == 0:
            self.target_net.load_state_dict(self.q_net.state_dict())

    def _train_step(self) -> None:
        bs = min(self.config.batch_size, self._size)
        idx = self._rng.integers(0, self._size, size=bs)
        obs = torch.from_numpy(self._obs[idx])
        nxt = torch.from_numpy(self._next[idx])
        act = torch.from_numpy(self._act[idx])
        rew = torch.from_numpy(self._rew[idx])
        disc = torch.from_numpy(self._disc[idx])
        term = torch.from_numpy(self._term[idx])
        with torch.no_grad():
            next_q = self.target_net(nxt).max(dim=1).values
            target = rew + disc * (1.0 - term) * next_q
        q = self.q_net(obs).gather(1, act.unsqueeze(1)).squeeze(1)
        loss = nn.functional.smooth_l1_loss(q, target)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(self.q_net.parameters(), self.config.max_grad_norm)
        self.optimizer.step()
        self.grad_steps += 1

    def end_episode(self) -> None:
        self._age += 1.0
        self._update_epsilon()

    def finish(self) -> None:
        """Nothing is pending: DQN trains as it goes."""

    def replay(self) -> dict[str, np.ndarray]:
        """The newest ``config.inherited_replay`` stored transitions, oldest first, keyed
        ``"replay.<field>"`` (see :data:`REPLAY_FIELDS`)."""
        k = min(self._size, self.config.inherited_replay)
        idx = (self._pos - k + np.arange(k)) % self.config.buffer_size
        return {"replay.obs": self._obs[idx], "replay.next_obs": self._next[idx],
                "replay.action": self._act[idx], "replay.reward": self._rew[idx],
                "replay.discount": self._disc[idx], "replay.terminated": self._term[idx]}

    def get_state(self) -> dict[str, np.ndarray]:
        c = self.config
        state = net_state("q_net", self.q_net)
        state["age"] = np.array(self._age, dtype=np.float64)
        if c.inherit_target:
            state.update(net_state("target_net", self.target_net))
        if c.inherit_optimizer:
            state.update(adam_state_arrays(self.optimizer, "q_net", self.q_net))
        if c.inherited_replay:
            state.update(self.replay())
        return state

    def set_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Load a learned state. The weights and age are required; the target network, Adam
        moments and replay buffer that this config inherits may each be absent (a state of
        weights only), and then start as after :meth:`DQNLearner.build` (the target a copy of
        the online network)."""
        c = self.config
        expected = net_shapes("q_net", self.q_net)
        expected["age"] = ()
        optional = {}
        if c.inherit_target:
            optional["target"] = net_shapes("target_net", self.target_net)
        if c.inherit_optimizer:
            optional["adam"] = {f"adam_{mv}.{k}": s for k, s in expected.items() if k != "age"
                                for mv in ("m", "v")} | {"adam_step": ()}
        skip = replay_keys() if c.inherited_replay else []
        checked = split_optional(state, expected, optional, skip)
        replay = check_replay(state, self.encoder.dim, self.n_actions) if skip else None
        load_net("q_net", self.q_net, checked)
        if "target_net.0.weight" in checked:
            load_net("target_net", self.target_net, checked)
        else:
            self.target_net.load_state_dict(self.q_net.state_dict())
        load_adam_state(self.optimizer, "q_net", self.q_net, checked)
        self._age = float(checked["age"])
        self._update_epsilon()
        if replay is not None:
            self._load_replay(replay)

    def _load_replay(self, replay: Mapping[str, np.ndarray]) -> None:
        cap = self.config.buffer_size
        n = min(len(replay["action"]), cap)
        sl = slice(len(replay["action"]) - n, None)
        self._obs[:n] = replay["obs"][sl]
        self._next[:n] = replay["next_obs"][sl]
        self._act[:n] = replay["action"][sl]
        self._rew[:n] = replay["reward"][sl]
        self._disc[:n] = replay["discount"][sl]
        self._term[:n] = replay["terminated"][sl]
        self._size = n
        self._pos = n % cap
