"""Deep Q-learning, the one implementation: many DQN learners trained together.

:class:`StackedDQN` keeps every member's online and target weights as tensors with a leading
member axis, its replay buffer as one slice of stacked numpy arrays, its own Adam moments and
step count, its own epsilon and its own ``np.random.default_rng(seed)``. One learner
(``DQNLearner().build(...)``) is a stack of one seen through
:class:`~evorl_deap.learners.member.StackMember`. See :mod:`evorl_deap.learners.dqn` for the
algorithm and its settings.

A gradient step for the members that train at once is one batched forward
(``torch.baddbmm``) and one backward of the *sum* of the members' losses: members share no
parameters, so each member's gradient is exactly the gradient of its own loss. Gradient
clipping and Adam then run per member on the stacked tensors. Per member: the counters
(``learning_starts``, ``train_freq``, ``gradient_steps``, ``target_update_interval``) count
the member's own transitions, a minibatch is ``min(batch_size, stored)`` (members with equal
sizes step together), and the random draws are the member's own, in a fixed order (act: one
uniform, two when exploring; train: one ``integers`` minibatch draw), so a member's results do
not depend on who else is in the stack except through float rounding (batched matrix
products sum in another order than one network's).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch

from evorl_deap.learners._stacked import (
    ObservationRows,
    adam_from_state,
    adam_keys,
    check_seeds,
    clipped_adam_step,
    initial_rows,
    layer_shapes,
    layer_views,
    row_state,
    state_row,
)
from evorl_deap.learners._torch import ObsEncoder, make_mlp, torch_generator
from evorl_deap.learners.base import discrete_actions, split_optional
from evorl_deap.learners.dqn import REPLAY_FIELDS, DQNLearner, check_replay, replay_keys
from evorl_deap.learners.schedule import linear_by_age, scheduled_value

__all__ = ["StackedDQN"]

_ADAM_EPS = 1e-8


class StackedDQN(ObservationRows):
    """The networks, buffers, optimizers and exploration of many DQN learners.

    Build with :meth:`build`. Methods take ``members``, an int array of distinct member
    indices (one per row; repeats are allowed in greedy :meth:`act`), and per-row arrays
    aligned with it.
    """

    #: What :class:`~evorl_deap.learners.member.StackMember` reads of its member: its name
    #: there and the per-member array here.
    PER_MEMBER = {"age": "age", "epsilon": "epsilon", "transitions": "steps",
                  "stored": "size", "grad_steps": "grad_steps"}

    def __init__(self, config: DQNLearner, encoder: ObsEncoder, n_actions: int,
                 seeds: Sequence[int | None]) -> None:
        torch.set_num_threads(config.num_threads)
        self.config = config
        self.gamma = float(config.gamma)
        self.n_actions = n_actions
        self.encoder = encoder
        n = len(seeds)
        self.n = n
        self.rngs = [np.random.default_rng(s) for s in seeds]
        rows = [initial_rows(make_mlp(encoder.dim, config.hidden, n_actions, "relu",
                                      torch_generator(s, g), 1.0, config.weight_init))
                for s, g in zip(seeds, self.rngs)]
        #: ``(out, in)`` of each layer; a member's weights are one flat row of :attr:`flat`.
        self.shapes = rows[0][1]
        self.flat = torch.stack([r for r, _ in rows])
        self.target = self.flat.clone()
        self._m = torch.zeros_like(self.flat)
        self._v = torch.zeros_like(self.flat)
        self._adam_steps = np.zeros(n, dtype=np.int64)
        #: Gradient steps each member took since the stack was built.
        self.grad_steps = np.zeros(n, dtype=np.int64)
        self.age = np.zeros(n, dtype=np.float64)
        #: Transitions observed by each member since the stack was built (skipped ones too).
        self.steps = np.zeros(n, dtype=np.int64)
        self.epsilon = np.array([self._epsilon(m) for m in range(n)], dtype=np.float64)
        cap, dim = config.buffer_size, encoder.dim
        self._obs = np.zeros((n, cap, dim), dtype=np.float32)
        self._next = np.zeros((n, cap, dim), dtype=np.float32)
        self._act = np.zeros((n, cap), dtype=np.int64)
        self._rew = np.zeros((n, cap), dtype=np.float32)
        self._disc = np.zeros((n, cap), dtype=np.float32)
        self._term = np.zeros((n, cap), dtype=np.float32)
        #: Transitions in each member's replay buffer (inherited ones included).
        self.size = np.zeros(n, dtype=np.int64)
        self._pos = np.zeros(n, dtype=np.int64)

    @classmethod
    def build(
        cls,
        config: DQNLearner,
        observation_space,
        action_space,
        states: Sequence[Mapping[str, np.ndarray] | None],
        seeds: Sequence[int | None],
    ) -> StackedDQN:
        """Stack one learner per entry of ``states`` (``None``: fresh weights), member ``i``
        drawing its initial weights and its random numbers from ``seeds[i]``.

        :raises TypeError: if ``config`` is not a :class:`~evorl_deap.learners.DQNLearner`.
        :raises ValueError: if the lengths differ or are 0, or a state does not fit the
            network (see :meth:`load`).
        """
        if not isinstance(config, DQNLearner):
            raise TypeError(f"config must be a DQNLearner; got {type(config).__name__}")
        check_seeds(states, seeds)
        n_actions = discrete_actions(action_space, "DQNLearner")
        encoder = ObsEncoder(observation_space, config.obs_encoding, "DQNLearner")
        stack = cls(config, encoder, n_actions, seeds)
        for i, state in enumerate(states):
            if state is not None:
                stack.load(i, state)
        return stack

    def _epsilon(self, member: int) -> float:
        c = self.config
        if c.epsilon_schedule == "steps":
            return linear_by_age(self.steps[member], c.epsilon_start, c.epsilon_end,
                                 c.epsilon_decay_steps)
        return scheduled_value(c.epsilon_schedule, c.epsilon, float(self.age[member]),
                               c.epsilon_start, c.epsilon_end, c.epsilon_decay_episodes)

    def load(self, member: int, state: Mapping[str, np.ndarray]) -> None:
        """Set member ``member``'s learned state (from :meth:`state`). The weights and age
        are required; the target network, Adam moments and replay buffer that the config
        inherits may each be absent (a state of weights only): then the target is a copy of
        the online weights, and the moments and buffer stay as they are.

        :raises ValueError: naming missing or unexpected keys, a key and both shapes, or an
            invalid inherited value.
        """
        c = self.config
        expected = layer_shapes("q_net", self.shapes)
        optional = {}
        if c.inherit_target:
            optional["target"] = layer_shapes("target_net", self.shapes)
        if c.inherit_optimizer:
            optional["adam"] = adam_keys(expected)
        expected["age"] = ()
        skip = replay_keys() if c.inherited_replay else []
        checked = split_optional(state, expected, optional, skip)
        replay = check_replay(state, self.encoder.dim, self.n_actions) if skip else None
        nets = [("q_net", len(self.shapes))]
        adam = adam_from_state(checked, nets)
        self.flat[member] = state_row(checked, nets)
        if "target_net.0.weight" in checked:
            self.target[member] = state_row(checked, [("target_net", len(self.shapes))])
        else:
            self.target[member] = self.flat[member]
        if adam is not None:
            self._m[member], self._v[member], self._adam_steps[member] = adam
        self.age[member] = float(checked["age"])
        self.epsilon[member] = self._epsilon(member)
        if replay is not None:
            self._load_replay(member, replay)

    def _load_replay(self, member: int, replay: Mapping[str, np.ndarray]) -> None:
        cap = self.config.buffer_size
        n = min(len(replay["action"]), cap)
        sl = slice(len(replay["action"]) - n, None)
        for buf, key in zip(self._buffers(), REPLAY_FIELDS):
            buf[member, :n] = replay[key][sl]
        self.size[member] = n
        self._pos[member] = n % cap

    def _buffers(self) -> tuple[np.ndarray, ...]:
        """The replay arrays in the order of ``REPLAY_FIELDS``."""
        return self._obs, self._next, self._act, self._rew, self._disc, self._term

    # -- acting ------------------------------------------------------------------------------
    def layers(self, flat: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """``(weight (k, out, in), bias (k, out))`` views of each layer of flat rows ``flat``."""
        return layer_views(flat, self.shapes)

    def q_values(self, members: np.ndarray, x: np.ndarray, target: bool = False) -> torch.Tensor:
        """Q-values of each row's member for its encoded observation, shape ``(rows, actions)``."""
        flat = self.target if target else self.flat
        members = np.asarray(members, dtype=np.int64)
        h = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))
        with torch.no_grad():
            if members.size > 1 and (members == members[0]).all():  # one member's batch
                one = int(members[0])
                return _forward(self.layers(flat[one:one + 1]), h[None])[0]
            h = _forward(self.layers(flat.index_select(0, torch.from_numpy(members))), h[:, None])
        return h[:, 0, :]

    def act(self, members: np.ndarray, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        """Epsilon-greedy (``explore``) or greedy actions of each row's member."""
        x = self.encoder.encode_batch(obs)
        actions = self.q_values(members, x).argmax(dim=1).numpy().astype(np.int64)
        if explore:
            for j, m in enumerate(np.asarray(members).tolist()):
                rng = self.rngs[m]
                if rng.random() < self.epsilon[m]:
                    actions[j] = int(rng.random() * self.n_actions)
        return actions

    # -- learning ----------------------------------------------------------------------------
    def observe(
        self,
        members: np.ndarray,
        obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_obs: np.ndarray,
        discounts: np.ndarray,
        terminated: np.ndarray,
        feedback: np.ndarray,
    ) -> None:
        """One semi-MDP transition per row (stored unless it has no feedback under
        ``rewardless="skip"``), then the gradient steps and target updates the members'
        counters call for."""
        c = self.config
        members = np.asarray(members, dtype=np.int64)
        self.steps[members] += 1
        if c.epsilon_schedule == "steps":
            for m in members.tolist():
                self.epsilon[m] = self._epsilon(m)
        store = np.ones(members.size, dtype=bool) if c.rewardless == "zero" else feedback
        if store.any():
            ms = members[store]
            pos = self._pos[ms]
            self._obs[ms, pos] = self.encoder.encode_batch(obs[store])
            self._next[ms, pos] = self.encoder.encode_batch(next_obs[store])
            self._act[ms, pos] = actions[store]
            self._rew[ms, pos] = rewards[store]
            self._disc[ms, pos] = discounts[store]
            self._term[ms, pos] = terminated[store]
            self._pos[ms] = (pos + 1) % c.buffer_size
            self.size[ms] = np.minimum(self.size[ms] + 1, c.buffer_size)
        steps = self.steps[members]
        train = members[(steps > c.learning_starts) & (steps % c.train_freq == 0)
                        & (self.size[members] > 0)]
        if train.size:
            # Members step in ascending order of their index within a group of one batch
            # size; each member's draws are its own, so the grouping changes no result.
            sizes = np.minimum(self.size[train], c.batch_size)
            groups = [train[sizes == b] for b in np.unique(sizes).tolist()]
            for _ in range(c.gradient_steps):
                for group in groups:
                    self._train_step(group)
        sync = members[steps % c.target_update_interval == 0]
        if sync.size:
            idx = torch.from_numpy(sync)
            self.target.index_copy_(0, idx, self.flat.index_select(0, idx))

    def _train_step(self, members: np.ndarray) -> None:
        """One gradient step for ``members``, whose minibatches are equally large."""
        c = self.config
        bs = int(min(self.size[members[0]], c.batch_size))
        idx = np.stack([self.rngs[m].integers(0, self.size[m], size=bs)
                        for m in members.tolist()])
        rows = members[:, None]
        obs = torch.from_numpy(self._obs[rows, idx])
        nxt = torch.from_numpy(self._next[rows, idx])
        act = torch.from_numpy(self._act[rows, idx])
        rew = torch.from_numpy(self._rew[rows, idx])
        disc = torch.from_numpy(self._disc[rows, idx])
        term = torch.from_numpy(self._term[rows, idx])
        t_idx = torch.from_numpy(members)
        with torch.no_grad():
            next_q = _forward(self.layers(self.target.index_select(0, t_idx)), nxt)
            target = rew + disc * (1.0 - term) * next_q.max(dim=2).values
        params = self.flat.index_select(0, t_idx).requires_grad_()
        q = _forward(self.layers(params), obs).gather(2, act.unsqueeze(2)).squeeze(2)
        # Sum over members of each member's mean Huber loss: per-member gradients.
        loss = torch.nn.functional.smooth_l1_loss(q, target, reduction="none").mean(dim=1).sum()
        (grad,) = torch.autograd.grad(loss, params)
        with torch.no_grad():
            self._adam_steps[members] += 1
            m_k = self._m.index_select(0, t_idx)
            v_k = self._v.index_select(0, t_idx)
            update = clipped_adam_step(grad, m_k, v_k, self._adam_steps[members].astype(np.float64),
                                       c.learning_rate, c.max_grad_norm, _ADAM_EPS)
            self._m.index_copy_(0, t_idx, m_k)
            self._v.index_copy_(0, t_idx, v_k)
            self.flat.index_copy_(0, t_idx, params.detach() - update)
        self.grad_steps[members] += 1

    def end_episode(self, members: np.ndarray) -> None:
        """One more episode of age for each member; the age schedule follows."""
        self.age[members] += 1.0
        if self.config.epsilon_schedule != "steps":
            for m in np.asarray(members).tolist():
                self.epsilon[m] = self._epsilon(m)

    def finish(self, members: np.ndarray) -> None:
        """Nothing is pending: DQN trains as it goes."""

    def state(self, member: int) -> dict[str, np.ndarray]:
        """Member ``member``'s learned state: the online weights (``q_net.*``) and ``age``, and
        what the config inherits: ``target_net.*``, Adam's ``adam_m.*`` / ``adam_v.*`` /
        ``adam_step``, the newest ``replay.*`` rows (oldest first)."""
        c = self.config
        out = row_state(self.layers(self.flat[member:member + 1]), "q_net")
        out["age"] = np.array(self.age[member], dtype=np.float64)
        if c.inherit_target:
            out.update(row_state(self.layers(self.target[member:member + 1]), "target_net"))
        if c.inherit_optimizer:
            for mv, t in (("m", self._m), ("v", self._v)):
                rows = row_state(self.layers(t[member:member + 1]), "q_net")
                out.update({f"adam_{mv}.{k}": v for k, v in rows.items()})
            out["adam_step"] = np.array(float(self._adam_steps[member]), dtype=np.float64)
        if c.inherited_replay:
            k = int(min(self.size[member], c.inherited_replay))
            idx = (self._pos[member] - k + np.arange(k)) % c.buffer_size
            out.update({f"replay.{f}": buf[member, idx]
                        for f, buf in zip(REPLAY_FIELDS, self._buffers())})
        return out


def _forward(layers, x: torch.Tensor) -> torch.Tensor:
    """Batched MLP: ``x`` (k, rows, in) through per-member layers ``(w (k, out, in), b)``."""
    last = len(layers) - 1
    for i, (w, b) in enumerate(layers):
        x = torch.baddbmm(b.unsqueeze(1), x, w.transpose(1, 2))
        if i != last:
            x = torch.relu(x)
    return x
