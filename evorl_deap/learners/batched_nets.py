"""Many DQN learners trained together: stacked weights, one batched gradient step for all.

A population-batched infancy runs one row per individual in lockstep. :class:`StackedDQN` keeps
every member's online and target weights as tensors with a leading member axis, its replay
buffer as one slice of stacked numpy arrays, its own Adam moments and step count, its own
epsilon and its own ``np.random.default_rng(seed)``. A gradient step for the members that train
at once is one batched forward (``torch.baddbmm``) and one backward of the *sum* of the members'
losses: members share no parameters, so each member's gradient is exactly the gradient of its
own loss. Gradient clipping and Adam then run per member on the stacked tensors.

Per member it is the algorithm of :class:`~evorl_deap.learners.dqn.DQNAgent`: the same
initial weights, the same counters (``learning_starts``, ``train_freq``, ``gradient_steps``,
``target_update_interval`` counted in the member's own transitions), the same minibatch size
(``min(batch_size, stored)``; members with equal sizes step together), the same inherited
state (replay rows, target network, Adam moments, as the config says), the same random draws
in the same order (act: one uniform, two when exploring; train: one ``integers`` minibatch
draw).
The float results agree with the single agent to rounding (batched matrix products sum in
another order), not bit for bit.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np
import torch

from evorl_deap.learners._stacked import (
    adam_rows,
    build_agents,
    clipped_adam_step,
    layer_views,
    row_state,
)
from evorl_deap.learners.dqn import DQNAgent, DQNLearner, check_replay, replay_keys
from evorl_deap.learners.schedule import linear_by_age, scheduled_value

__all__ = ["StackedDQN"]

_ADAM_EPS = 1e-8


class StackedDQN:
    """The networks, buffers, optimizers and exploration of many DQN learners.

    Build with :meth:`build`. Methods take ``members``, an int array of distinct member
    indices (one per row), and per-row arrays aligned with it.
    """

    def __init__(self, config: DQNLearner, agents: Sequence[DQNAgent]) -> None:
        torch.set_num_threads(config.num_threads)
        self.config = config
        self.gamma = float(config.gamma)
        self.n_actions = agents[0].n_actions
        self.encoder = agents[0].encoder
        n = len(agents)
        self.n = n
        linears = [[m for m in a.q_net if isinstance(m, torch.nn.Linear)] for a in agents]
        #: ``(out, in)`` of each layer; a member's weights are one flat row of :attr:`flat`.
        self.shapes = [tuple(lin.weight.shape) for lin in linears[0]]
        self.flat = torch.stack([
            torch.cat([t.detach().reshape(-1) for lin in ls for t in (lin.weight, lin.bias)])
            for ls in linears
        ])
        self.target = torch.stack([
            torch.cat([t.detach().reshape(-1) for lin in a.target_net
                       if isinstance(lin, torch.nn.Linear) for t in (lin.weight, lin.bias)])
            for a in agents
        ])
        self._m, self._v, self._adam_steps = adam_rows(agents, lambda a: a.q_net.parameters())
        #: Gradient steps each member took since the stack was built.
        self.grad_steps = np.zeros(n, dtype=np.int64)
        self.rngs = [a._rng for a in agents]
        self.age = np.array([a.age for a in agents], dtype=np.float64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.epsilon = np.array([a.epsilon for a in agents], dtype=np.float64)
        cap, dim = config.buffer_size, self.encoder.dim
        self._obs = np.zeros((n, cap, dim), dtype=np.float32)
        self._next = np.zeros((n, cap, dim), dtype=np.float32)
        self._act = np.zeros((n, cap), dtype=np.int64)
        self._rew = np.zeros((n, cap), dtype=np.float32)
        self._disc = np.zeros((n, cap), dtype=np.float32)
        self._term = np.zeros((n, cap), dtype=np.float32)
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
        """Stack one learner per entry of ``states`` (``None``: fresh weights).

        Member ``i`` starts as ``config.build(..., seed=seeds[i])`` after
        ``set_state(states[i])``.

        :raises ValueError: if a state does not fit the network (as ``set_state`` would).
        """
        rows = replay_keys()
        bare = [None if s is None or not isinstance(s, Mapping)
                else {k: v for k, v in s.items() if k not in rows or not config.inherited_replay}
                for s in states]
        agents = build_agents(config, DQNLearner, observation_space, action_space, bare, seeds,
                              prepare=_replace_buffer)
        stack = cls(config, agents)
        if config.inherited_replay:
            for i, s in enumerate(states):
                replay = None if s is None else check_replay(s, stack.encoder.dim,
                                                             stack.n_actions)
                if replay is not None:
                    stack._load_replay(i, replay)
        return stack

    def _load_replay(self, member: int, replay: Mapping[str, np.ndarray]) -> None:
        cap = self.config.buffer_size
        n = min(len(replay["action"]), cap)
        sl = slice(len(replay["action"]) - n, None)
        for buf, key in ((self._obs, "obs"), (self._next, "next_obs"), (self._act, "action"),
                         (self._rew, "reward"), (self._disc, "discount"),
                         (self._term, "terminated")):
            buf[member, :n] = replay[key][sl]
        self.size[member] = n
        self._pos[member] = n % cap

    # -- acting ------------------------------------------------------------------------------
    def layers(self, flat: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """``(weight (k, out, in), bias (k, out))`` views of each layer of flat rows ``flat``."""
        return layer_views(flat, self.shapes)

    def q_values(self, members: np.ndarray, x: np.ndarray, target: bool = False) -> torch.Tensor:
        """Q-values of each row's member for its encoded observation, shape ``(rows, actions)``."""
        flat = self.target if target else self.flat
        idx = torch.from_numpy(np.asarray(members, dtype=np.int64))
        h = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))[:, None, :]
        with torch.no_grad():
            h = _forward(self.layers(flat.index_select(0, idx)), h)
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
        """One semi-MDP transition per row (see :meth:`DQNAgent.observe`), then the gradient
        steps and target updates the members' counters call for."""
        c = self.config
        members = np.asarray(members, dtype=np.int64)
        self.steps[members] += 1
        if c.epsilon_schedule == "steps":
            for m in members.tolist():
                self.epsilon[m] = linear_by_age(self.steps[m], c.epsilon_start, c.epsilon_end,
                                                c.epsilon_decay_steps)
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
        c = self.config
        self.age[members] += 1.0
        if c.epsilon_schedule != "steps":
            for m in np.asarray(members).tolist():
                self.epsilon[m] = scheduled_value(
                    c.epsilon_schedule, c.epsilon, float(self.age[m]), c.epsilon_start,
                    c.epsilon_end, c.epsilon_decay_episodes,
                )

    def finish(self, members: np.ndarray) -> None:
        """Nothing is pending: DQN trains as it goes (``DQNAgent.finish``)."""

    def state(self, member: int) -> dict[str, np.ndarray]:
        """Member ``member``'s learned state, as ``DQNAgent.get_state`` returns it."""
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
            out.update({"replay.obs": self._obs[member, idx], "replay.next_obs":
                        self._next[member, idx], "replay.action": self._act[member, idx],
                        "replay.reward": self._rew[member, idx], "replay.discount":
                        self._disc[member, idx], "replay.terminated": self._term[member, idx]})
        return out


def _replace_buffer(config: DQNLearner) -> DQNLearner:
    """The config with a one-slot buffer and no inherited replay: for building agents whose
    buffers are not used (the stack loads inherited replay rows itself)."""
    return dataclasses.replace(config, buffer_size=1, inherit_buffer=0)


def _forward(layers, x: torch.Tensor) -> torch.Tensor:
    """Batched MLP: ``x`` (k, rows, in) through per-member layers ``(w (k, out, in), b)``."""
    last = len(layers) - 1
    for i, (w, b) in enumerate(layers):
        x = torch.baddbmm(b.unsqueeze(1), x, w.transpose(1, 2))
        if i != last:
            x = torch.relu(x)
    return x
