"""Deep Q-learning (DQN): an MLP Q-network, a replay buffer, a target network, Huber loss, Adam.

Training follows the semi-MDP protocol: each stored transition keeps its own discount
(``gamma**k``), and the target is ``r + discount * max_a Q_target(s', a)`` unless terminated.
The counters ``train_freq``, ``gradient_steps``, ``learning_starts`` and
``target_update_interval`` count the learner's own transitions (``observe`` calls), like
Stable-Baselines3 counts env steps, so the rl-zoo settings can be passed unchanged.

The defaults are chosen for Evo-RL's short infancies (about 10 episodes, with a fresh replay
buffer each time, because buffers are not inherited): learning starts after 100 transitions
and the network trains on every transition, where the zoo's ``learning_starts=1000`` would
often train nothing in an infancy. Only the online network's weights (and the age) are the
learned state.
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
    check_choice,
    check_common,
    check_int,
    check_positive,
    check_state,
    check_unit,
    discrete_actions,
)
from evorl_deap.learners.schedule import linear_by_age, scheduled_value

__all__ = ["DQNAgent", "DQNLearner"]

DQN_SCHEDULES = ("constant", "age", "steps")


@dataclass(frozen=True)
class DQNLearner(NetStateMerging):
    """Configuration of a DQN learner (build a live one with :meth:`build`).

    The rl-zoo CartPole-v1 settings are ``DQNLearner(learning_rate=2.3e-3, hidden=(256, 256),
    buffer_size=100_000, learning_starts=1000, target_update_interval=10, train_freq=256,
    gradient_steps=128, epsilon_schedule="steps", epsilon_end=0.04, epsilon_decay_steps=8000)``.
    """

    #: Discount per environment step.
    gamma: float = 0.99
    #: Adam step size.
    learning_rate: float = 1e-3
    #: Hidden layer sizes of the Q-network (ReLU).
    hidden: tuple[int, ...] = (64, 64)
    #: ``"orthogonal"``: orthogonal weights, gain sqrt(2), zero biases; ``"uniform"``:
    #: PyTorch's ``nn.Linear`` initialisation (SB3's and CleanRL's DQN). Orthogonal learns
    #: faster in short infancies (CartPole-v1, these defaults with ``train_freq=2``, 60
    #: episodes: greedy return > 140 for 2 of 3 seeds vs 1 of 3); with the zoo's 50k steps
    #: the two were within seed noise (see ``benchmarks/rl_only.py``, which uses "uniform").
    weight_init: str = "orthogonal"
    #: Transitions per gradient step.
    batch_size: int = 64
    #: Replay buffer capacity (transitions; FIFO).
    buffer_size: int = 50_000
    #: Transitions collected before the first gradient step.
    learning_starts: int = 100
    #: Train every this many transitions.
    train_freq: int = 1
    #: Gradient steps each time training runs.
    gradient_steps: int = 1
    #: Copy the online weights to the target network every this many transitions.
    target_update_interval: int = 250
    #: Gradient-norm clip.
    max_grad_norm: float = 10.0
    #: ``"age"``: epsilon decays with lineage age (episodes); ``"steps"``: with this learner's
    #: own transitions (SB3's exploration_fraction * total steps; not inherited);
    #: ``"constant"``: fixed ``epsilon``.
    epsilon_schedule: str = "age"
    #: Epsilon of the ``"constant"`` schedule.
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
        for name in ("learning_starts", "epsilon_decay_steps"):
            check_int(name, getattr(self, name), 0)
        _check_hidden(self.hidden)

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


class DQNAgent(ActsThroughViews):
    """A live DQN learner; see :class:`DQNLearner` for the settings."""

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
        self._update_epsilon()

    @property
    def epsilon(self) -> float:
        """The current exploration rate."""
        return self._eps

    @property
    def age(self) -> float:
        """Lineage age: infancy episodes trained by this state's ancestors and itself."""
        return self._age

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
        if self._steps > c.learning_starts and self._steps % c.train_freq == 0:
            if self._size >= c.batch_size:
                for _ in range(c.gradient_steps):
                    self._train_step()
        if self._steps % c.target_update_interval == 0:
            self.target_net.load_state_dict(self.q_net.state_dict())

    def _train_step(self) -> None:
        idx = self._rng.integers(0, self._size, size=self.config.batch_size)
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

    def end_episode(self) -> None:
        self._age += 1.0
        self._update_epsilon()

    def finish(self) -> None:
        """Nothing is pending: DQN trains as it goes."""

    def get_state(self) -> dict[str, np.ndarray]:
        state = net_state("q_net", self.q_net)
        state["age"] = np.array(self._age, dtype=np.float64)
        return state

    def set_state(self, state: Mapping[str, np.ndarray]) -> None:
        expected = net_shapes("q_net", self.q_net)
        expected["age"] = ()
        checked = check_state(state, expected)
        load_net("q_net", self.q_net, checked)
        self.target_net.load_state_dict(self.q_net.state_dict())
        self._age = float(checked["age"])
        self._update_epsilon()
