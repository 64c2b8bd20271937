"""Deep Q-learning, the one implementation: many DQN learners trained together.

:class:`StackedDQN` keeps every member's online and target weights, replay buffer, Adam
moments, epsilon and generator, and trains the members together as ``_stacked.py`` describes;
:mod:`evorl_deap.learners.dqn` has the algorithm and its settings. Per member, the counters
(``learning_starts``, ``train_freq``, ``gradient_steps``, ``target_update_interval``) count
the member's own transitions, a minibatch is ``min(batch_size, stored)`` (members with equal
sizes step together), and the random draws are, in order: act, one uniform, two when
exploring; train, one ``integers`` minibatch draw.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch

from evorl_deap.learners._stacked import (
    MemberRows,
    NetStack,
    clipped_adam_step,
    mlp_forward,
    state_row,
)
from evorl_deap.learners._torch import make_mlp, subnormals_flushed
from evorl_deap.learners.dqn import DQNLearner
from evorl_deap.learners.schedule import linear_by_age, scheduled_value

__all__ = ["StackedDQN"]

_ADAM_EPS = 1e-8
#: The replay buffer's arrays in a learned state, as ``"replay.<field>"`` (one row each).
REPLAY_FIELDS = ("obs", "next_obs", "action", "reward", "discount", "terminated")
REPLAY_KEYS = tuple(f"replay.{f}" for f in REPLAY_FIELDS)


class StackedDQN(NetStack):
    """The networks, buffers, optimizers and exploration of many DQN learners (build with
    :meth:`~evorl_deap.learners.member.Stack.build`)."""

    CONFIG = DQNLearner
    PER_MEMBER = {"age": "age", "epsilon": "epsilon", "transitions": "steps",
                  "stored": "size", "grad_steps": "grad_steps"}

    def __init__(self, config: DQNLearner, encoder, n_actions: int,
                 seeds: Sequence[int | None]) -> None:
        super().__init__(config, encoder, n_actions, seeds, config.buffer_size)
        self.target = self.flat.clone()
        self.epsilon = np.array([self._epsilon(m) for m in range(self.n)], dtype=np.float64)
        self._pos = np.zeros(self.n, dtype=np.int64)

    def draw(self, gen: torch.Generator) -> torch.nn.Sequential:
        """One member's fresh Q-network."""
        c = self.config
        return make_mlp(self.encoder.dim, c.hidden, self.n_actions, "relu", gen, 1.0,
                        c.weight_init)

    def nets(self) -> list[tuple[str, int]]:
        """The networks of a member's row, with their numbers of layers."""
        return [("q_net", len(self.shapes))]

    @property
    def _target_nets(self) -> list[tuple[str, int]]:
        """:meth:`nets` of a row of the target network."""
        return [("target_net", len(self.shapes))]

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
        optional = {"target": self._row_shapes(self._target_nets)} if c.inherit_target else {}
        if c.inherited_replay:
            n = np.shape(state["replay.action"])[:1] if "replay.action" in state else ()
            optional["replay"] = {k: (*n, self.encoder.dim) if k.endswith("obs") else n
                                  for k in REPLAY_KEYS}
        checked = self._check(state, optional)
        act = checked.get("replay.action")
        if act is not None and act.size and (act.min() < 0 or act.max() >= self.n_actions
                                             or not np.array_equal(act, np.round(act))):
            raise ValueError(f"state['replay.action'] must hold actions in [0, {self.n_actions})")
        self._set(member, checked)
        if "target_net.0.weight" in checked:
            self.target[member] = state_row(checked, self._target_nets)
        else:
            self.target[member] = self.flat[member]
        self.epsilon[member] = self._epsilon(member)
        if act is not None:
            self._load_replay(member, checked)

    def _load_replay(self, member: int, state: Mapping[str, np.ndarray]) -> None:
        """The newest ``replay.*`` rows of a checked state, as many as the buffer holds."""
        cap = self.config.buffer_size
        n = min(len(state["replay.action"]), cap)
        sl = slice(len(state["replay.action"]) - n, None)
        for buf, field in zip(self._buffers(), REPLAY_FIELDS):
            buf[member, :n] = state[f"replay.{field}"][sl]
        self.size[member] = n
        self._pos[member] = n % cap

    def _buffers(self) -> tuple[np.ndarray, ...]:
        """The replay arrays in the order of ``REPLAY_FIELDS``."""
        return self._obs, self._next, self._act, self._rew, self._disc, self._term

    # -- acting ------------------------------------------------------------------------------
    def q_values(self, members: np.ndarray, x: np.ndarray) -> torch.Tensor:
        """Q-values of each row's member for its encoded observation, shape ``(rows, actions)``."""
        members = np.asarray(members, dtype=np.int64)
        h = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))
        with torch.no_grad():
            if members.size > 1 and (members == members[0]).all():  # one member's batch
                one = int(members[0])
                return _forward(self.layers(self.flat[one:one + 1]), h[None])[0]
            rows = self.flat.index_select(0, torch.from_numpy(members))
            h = _forward(self.layers(rows), h[:, None])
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
    def observe(self, members: np.ndarray, obs: np.ndarray, actions: np.ndarray,
                rewards: np.ndarray, next_obs: np.ndarray, discounts: np.ndarray,
                terminated: np.ndarray, feedback: np.ndarray) -> None:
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
            self._store(ms, pos, store, obs, next_obs, actions, rewards, discounts, terminated)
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
            with subnormals_flushed():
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
        obs, nxt, act, rew, disc, term = (torch.from_numpy(buf[rows, idx])
                                          for buf in self._buffers())
        pick = MemberRows(members)
        with torch.no_grad():
            next_q = _forward(self.layers(pick.take(self.target)), nxt)
            target = rew + disc * (1.0 - term) * next_q.max(dim=2).values
        params = pick.take(self.flat)
        # Each layer's weight and bias are the leaves: no slicing of the rows to walk back.
        leaves = [t.detach().requires_grad_() for wb in self.layers(params) for t in wb]
        q = _forward(zip(leaves[::2], leaves[1::2]), obs).gather(2, act.unsqueeze(2)).squeeze(2)
        # Sum over members of each member's mean Huber loss: per-member gradients.
        loss = torch.nn.functional.smooth_l1_loss(q, target, reduction="none").mean(dim=1).sum()
        grads = torch.autograd.grad(loss, leaves)
        with torch.no_grad():
            grad = torch.cat([g.reshape(members.size, -1) for g in grads], dim=1)
            self._adam_steps[members] += 1
            m_k, v_k = pick.take(self._m), pick.take(self._v)
            params = params.detach()
            clipped_adam_step(params, grad, m_k, v_k, self._adam_steps[members].astype(np.float64),
                              c.learning_rate, c.max_grad_norm, _ADAM_EPS)
            pick.put(self._m, m_k)
            pick.put(self._v, v_k)
            pick.put(self.flat, params)
        self.grad_steps[members] += 1

    def end_episode(self, members: np.ndarray) -> None:
        """One more episode of age for each member; the age schedule follows."""
        self.age[members] += 1.0
        if self.config.epsilon_schedule != "steps":
            for m in np.asarray(members).tolist():
                self.epsilon[m] = self._epsilon(m)

    def state(self, member: int) -> dict[str, np.ndarray]:
        """Member ``member``'s learned state: the online weights (``q_net.*``), ``age``, and
        what the config inherits: Adam's ``adam_m.*`` / ``adam_v.*`` / ``adam_step``,
        ``target_net.*``, the newest ``replay.*`` rows (oldest first)."""
        c = self.config
        out = super().state(member)
        if c.inherit_target:
            out.update(self._row_state(self.target, member, self._target_nets))
        if c.inherited_replay:
            k = int(min(self.size[member], c.inherited_replay))
            idx = (self._pos[member] - k + np.arange(k)) % c.buffer_size
            out.update({f"replay.{f}": buf[member, idx]
                        for f, buf in zip(REPLAY_FIELDS, self._buffers())})
        return out


def _forward(layers, x: torch.Tensor) -> torch.Tensor:
    """The ReLU Q-network: ``x`` (k, rows, in) through layers ``(w (k, out, in), b (k, out))``.

    The layers are views of flat rows, ``k`` members apart in memory; they are made contiguous
    first. A batched product of such strided matrices can round differently from the product
    of contiguous ones (MKL on an AMD EPYC, one observation per member: the 64 x 64 layer
    differed in the last bit), and a lone member's view counts as contiguous, so without the
    copy a member's network would act and learn differently in a stack than alone."""
    leaves = [t for w, b in layers
              for t in (w.contiguous().transpose(1, 2), b.contiguous().unsqueeze(1))]
    return mlp_forward(leaves, x, torch.relu)
