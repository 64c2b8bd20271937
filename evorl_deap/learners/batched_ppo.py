"""Proximal Policy Optimization, the one implementation: many PPO learners trained together.

:class:`StackedPPO` keeps every member's actor and critic as one row (so each member's
gradient-norm clip and Adam moments cover both networks), its rollout buffer, transition
count, age, update count and generator, and trains the members together as ``_stacked.py``
describes; :mod:`evorl_deap.learners.ppo` has the algorithm and its settings.

Acting is one batched numpy forward of every member's actor (``np.matmul`` over a contiguous
``(members, in, out)`` copy of the actor weights, refreshed after each update and load). An
update fires when a member's own buffer holds ``n_steps`` transitions; the members whose
buffers fill in the same :meth:`StackedPPO.observe` call train together, on one
``(members, parameters)`` tensor whose views are the autograd leaves. A member's random draws
are, in order: act, one uniform when exploring; update, one ``permutation(n)`` per epoch.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np
import torch

from evorl_deap.learners._stacked import (
    NetStack,
    check_members,
    clipped_adam_step,
    flat_rows,
    mlp_forward,
    transposed_rows,
)
from evorl_deap.learners._torch import make_mlp
from evorl_deap.learners.ppo import PPOLearner
from evorl_deap.learners.schedule import scheduled_value

__all__ = ["StackedPPO"]

_ADAM_EPS = 1e-5  # as Adam(eps=1e-5) of SB3's PPO


def sample_actions(logits: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Per row, the first action whose cumulative softmax weight of ``logits`` exceeds ``u``
    times the total (all in float32; ``u`` one uniform per row)."""
    p = np.exp(logits - logits.max(axis=1, keepdims=True))
    cum = np.cumsum(p, axis=1)
    actions = (cum <= (u * cum[:, -1])[:, None]).sum(axis=1)
    return np.minimum(actions, logits.shape[1] - 1).astype(np.int64)


class Rollout(NamedTuple):
    """The tensors of one update that its minibatches index, ``(k, n, ...)`` each."""

    obs: torch.Tensor
    act: torch.Tensor
    adv: torch.Tensor
    returns: torch.Tensor
    old_logp: torch.Tensor


def ppo_loss(c: PPOLearner, batch: Rollout, mb: torch.Tensor, actor, critic,
             clip: torch.Tensor, ent_t: torch.Tensor | None) -> torch.Tensor:
    """Each of ``k`` members' PPO loss on its minibatch ``mb`` (``(k, b)`` transition
    indices): the clipped policy loss, ``vf_coef`` times the value loss, minus ``ent_t``
    times the entropy (``ent_t``: one coefficient per member, or ``None``). ``actor`` and
    ``critic`` are the members' networks as ``mlp_forward`` takes them."""
    rows = torch.arange(mb.shape[0])[:, None]
    o_mb = batch.obs[rows, mb]
    logp_all = torch.log_softmax(mlp_forward(actor, o_mb), dim=2)
    logp = logp_all.gather(2, batch.act[rows, mb].unsqueeze(2)).squeeze(2)
    a = batch.adv[rows, mb]
    if c.normalize_advantage and mb.shape[1] > 1:
        a = (a - a.mean(dim=1, keepdim=True)) / (a.std(dim=1, keepdim=True) + 1e-8)
    ratio = torch.exp(logp - batch.old_logp[rows, mb])
    clipped = torch.minimum(torch.maximum(ratio, 1 - clip), 1 + clip)
    pg = -torch.min(ratio * a, clipped * a).mean(dim=1)
    v = mlp_forward(critic, o_mb).squeeze(2)
    v_loss = (v - batch.returns[rows, mb]).pow(2).mean(dim=1)
    loss = pg + c.vf_coef * v_loss
    if ent_t is not None:
        entropy = -(logp_all.exp() * logp_all).sum(dim=2).mean(dim=1)
        loss = loss - ent_t * entropy
    return loss


class StackedPPO(NetStack):
    """The networks, rollout buffers, optimizers and random streams of many PPO learners
    (build with :meth:`~evorl_deap.learners.member.Stack.build`)."""

    CONFIG = PPOLearner
    PER_MEMBER = {"age": "age", "transitions": "steps", "grad_steps": "grad_steps",
                  "updates": "updates", "ent_coef": "ent_coef", "buffered": "size"}

    def __init__(self, config: PPOLearner, encoder, n_actions: int,
                 seeds: Sequence[int | None]) -> None:
        super().__init__(config, encoder, n_actions, seeds, config.n_steps)
        self.n_actor = len(self.shapes) // 2
        #: Updates run by each member.
        self.updates = np.zeros(self.n, dtype=np.int64)
        self._brk = np.zeros(self._term.shape, dtype=bool)
        actor = self.shapes[:self.n_actor]
        self._aw = [np.empty((self.n, cols, rows), np.float32) for rows, cols in actor]
        self._ab = [np.empty((self.n, 1, rows), np.float32) for rows, _ in actor]
        self._refresh(np.arange(self.n))

    def draw(self, gen: torch.Generator) -> list[torch.nn.Module]:
        """One member's fresh actor and critic, their modules in one list."""
        c = self.config
        actor = make_mlp(self.encoder.dim, c.hidden, self.n_actions, "tanh", gen, 0.01)
        critic = make_mlp(self.encoder.dim, c.hidden, 1, "tanh", gen, 1.0)
        return [*actor, *critic]

    def nets(self) -> list[tuple[str, int]]:
        """The networks of a member's row, with their numbers of layers."""
        return [("actor", self.n_actor), ("critic", len(self.shapes) - self.n_actor)]

    def load(self, member: int, state: Mapping[str, np.ndarray]) -> None:
        """Set member ``member``'s learned state (from :meth:`state`). The weights and age
        are required; Adam's moments, if the config inherits them, may be absent (a state of
        weights only: the moments stay as they are).

        :raises ValueError: naming missing or unexpected keys, a key and both shapes, or an
            invalid inherited value.
        """
        self._set(member, self._check(state))
        self._refresh(np.array([member]))

    def ent_coef(self, member: int) -> float:
        """Member ``member``'s entropy coefficient at its lineage age."""
        c = self.config
        return scheduled_value(c.entropy_schedule, c.ent_coef, float(self.age[member]),
                               c.ent_coef_start, c.ent_coef_end, c.ent_decay_episodes)

    # -- weights -----------------------------------------------------------------------------
    def _refresh(self, members: np.ndarray) -> None:
        """Copy the actor weights of ``members`` into the acting arrays."""
        idx = torch.from_numpy(members)
        for j, (w, b) in enumerate(self.layers(self.flat.index_select(0, idx))[:self.n_actor]):
            self._aw[j][members] = w.transpose(1, 2).numpy()
            self._ab[j][members] = b.unsqueeze(1).numpy()

    # -- acting ------------------------------------------------------------------------------
    def logits(self, members: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Actor outputs of each row's member for its encoded observation ``(rows, actions)``.

        Rows of one member are stacked into one matrix product of that member's weights.
        """
        members = np.asarray(members, dtype=np.int64)
        counts = np.bincount(members, minlength=self.n)
        if counts.max(initial=0) <= 1:
            h = np.zeros((self.n, 1, x.shape[1]), dtype=np.float32)
            h[members, 0] = x
            return self._actor(h, slice(None))[members, 0]
        used, inv = np.unique(members, return_inverse=True)
        order = np.argsort(inv, kind="stable")
        starts = np.concatenate(([0], np.cumsum(counts[used])[:-1]))
        slot = np.empty(members.size, dtype=np.int64)
        slot[order] = np.arange(members.size) - starts[inv[order]]
        h = np.zeros((used.size, int(counts.max()), x.shape[1]), dtype=np.float32)
        h[inv, slot] = x
        return self._actor(h, used)[inv, slot]

    def _actor(self, h: np.ndarray, pick) -> np.ndarray:
        """``h`` (k, rows, in) through the acting copies of the actors ``pick`` selects."""
        for j, (w, b) in enumerate(zip(self._aw, self._ab)):
            h = np.matmul(h, w[pick]) + b[pick]
            if j != self.n_actor - 1:
                np.tanh(h, out=h)
        return h

    def act(self, members: np.ndarray, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        """Sampled (``explore``: one uniform of the row's member) or greedy actions."""
        members = check_members(members, self.n)
        x = self.encoder.encode_batch(obs)
        if x.shape[0] != members.size:
            raise ValueError(f"obs must have one row per member ({members.size}); got "
                             f"{x.shape[0]}")
        logits = self.logits(members, x)
        if not explore:
            return logits.argmax(axis=1).astype(np.int64)
        u = np.array([self.rngs[m].random() for m in members.tolist()], dtype=np.float32)
        return sample_actions(logits, u)

    def act_one(self, member: int, obs: np.ndarray, explore: bool = True) -> int:
        """:meth:`act` of one row, without the batch's bookkeeping."""
        if not 0 <= member < self.n:
            raise ValueError(f"member must be in [0, {self.n}); got {member!r}")
        x = self.encoder.encode_batch(obs[None])
        logits = self._actor(x[None], slice(member, member + 1))[0]
        if not explore:
            return int(logits[0].argmax())
        u = np.array([self.rngs[member].random()], dtype=np.float32)
        return int(sample_actions(logits, u)[0])

    # -- learning ----------------------------------------------------------------------------
    def observe(self, members: np.ndarray, obs: np.ndarray, actions: np.ndarray,
                rewards: np.ndarray, next_obs: np.ndarray, discounts: np.ndarray,
                terminated: np.ndarray, feedback: np.ndarray) -> None:
        """One semi-MDP transition per row (buffered unless it has no feedback under
        ``rewardless="skip"``, which breaks the member's chain instead); the members whose
        buffers reach ``n_steps`` then train together."""
        members = check_members(members, self.n)
        k = members.size
        for name, arr in (("obs", obs), ("actions", actions), ("rewards", rewards),
                          ("next_obs", next_obs), ("discounts", discounts),
                          ("terminated", terminated), ("feedback", feedback)):
            if len(arr) != k:
                raise ValueError(f"{name} must have one entry per member ({k}); got {len(arr)}")
        self.steps[members] += 1
        feedback = np.asarray(feedback, dtype=bool)
        if self.config.rewardless == "skip" and not feedback.all():
            skipped = members[~feedback]
            self._break(skipped)
            store = feedback
        else:
            store = np.ones(k, dtype=bool)
        if not store.any():
            return
        ms = members[store]
        pos = self.size[ms]
        self._store(ms, pos, store, obs, next_obs, actions, rewards, discounts, terminated)
        self._brk[ms, pos] = np.asarray(terminated, dtype=bool)[store]
        self.size[ms] = pos + 1
        full = ms[self.size[ms] >= self.config.n_steps]
        if full.size:
            self._update(full)

    def end_episode(self, members: np.ndarray) -> None:
        """Break each member's chain and add one episode of age."""
        members = check_members(members, self.n)
        self._break(members)
        self.age[members] += 1.0

    def finish(self, members: np.ndarray) -> None:
        """Train each member on the transitions collected since its last update (if at least
        two), then empty its buffer. Members with equally many
        transitions train together."""
        members = check_members(members, self.n)
        sizes = self.size[members]
        for n in np.unique(sizes[sizes >= 2]).tolist():
            self._update(members[sizes == n])
        self.size[members] = 0

    def chain_breaks(self, member: int) -> list[bool]:
        """Whether the GAE chain breaks after each of member ``member``'s buffered
        transitions (an episode's end, a termination, or a skipped transition next)."""
        return self._brk[member, :int(self.size[member])].tolist()

    def _break(self, members: np.ndarray) -> None:
        has = members[self.size[members] > 0]
        self._brk[has, self.size[has] - 1] = True

    def _update(self, members: np.ndarray) -> None:
        """PPO's epochs of minibatch steps for ``members``, whose buffers hold equally many
        transitions; empties their buffers."""
        c = self.config
        n = int(self.size[members[0]])
        idx = torch.from_numpy(members)
        obs = torch.from_numpy(self._obs[members, :n])
        act = torch.from_numpy(self._act[members, :n])
        self.size[members] = 0
        flat_p, params = transposed_rows(self.flat.index_select(0, idx), self.shapes)
        actor, critic = params[:2 * self.n_actor], params[2 * self.n_actor:]
        adv, returns, old_logp = self._advantages(members, n, obs, actor, critic)
        if c.anneal_steps is not None:
            frac = np.maximum(1.0 - self.steps[members] / c.anneal_steps, 0.0)
        else:
            frac = np.ones(members.size)
        ent = np.array([self.ent_coef(m) for m in members.tolist()])
        m_k, m_views = transposed_rows(self._m.index_select(0, idx), self.shapes)
        v_k, v_views = transposed_rows(self._v.index_select(0, idx), self.shapes)
        steps = self._adam_steps[members].astype(np.float64)
        for p in params:
            p.requires_grad_()
        batch = Rollout(obs, act, adv, returns, old_logp)
        lr = c.learning_rate * frac
        clip = torch.from_numpy((c.clip_range * frac).astype(np.float32))[:, None]
        ent_t = torch.from_numpy(ent.astype(np.float32)) if ent.any() else None
        bs = min(c.batch_size, n)
        for _ in range(c.n_epochs):
            perm = torch.from_numpy(np.stack([self.rngs[m].permutation(n)
                                              for m in members.tolist()]))
            for start in range(0, n, bs):
                loss = ppo_loss(c, batch, perm[:, start:start + bs], actor, critic, clip, ent_t)
                # Sum over members of each member's loss: per-member gradients.
                grads = torch.autograd.grad(loss.sum(), params)
                with torch.no_grad():
                    grad = torch.cat([g.reshape(members.size, -1) for g in grads], dim=1)
                    steps += 1.0
                    clipped_adam_step(flat_p, grad, m_k, v_k, steps, lr, c.max_grad_norm,
                                      _ADAM_EPS)
        self._adam_steps[members] = steps.astype(np.int64)
        self._m.index_copy_(0, idx, flat_rows(m_views))
        self._v.index_copy_(0, idx, flat_rows(v_views))
        self.flat.index_copy_(0, idx, flat_rows(params).detach())
        self._refresh(members)
        self.updates[members] += 1
        self.grad_steps[members] += c.n_epochs * -(-n // bs)

    def _advantages(self, members: np.ndarray, n: int, obs: torch.Tensor, actor, critic
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The semi-MDP GAE advantages, the returns and the old log-probabilities of the
        actions of ``members``' first ``n`` buffered transitions, ``(k, n)`` each."""
        rew = self._rew[members, :n]
        disc = self._disc[members, :n]
        term = self._term[members, :n]
        brk = self._brk[members, :n].astype(np.float32)
        brk[:, -1] = 1.0
        nxt = torch.from_numpy(self._next[members, :n])
        act = torch.from_numpy(self._act[members, :n])
        with torch.no_grad():
            values = mlp_forward(critic, obs).squeeze(2).numpy()
            next_values = mlp_forward(critic, nxt).squeeze(2).numpy()
            old_logp = torch.log_softmax(mlp_forward(actor, obs), dim=2)
            old_logp = old_logp.gather(2, act.unsqueeze(2)).squeeze(2)
        delta = rew + disc * (1.0 - term) * next_values - values
        link = disc * np.float32(self.config.gae_lambda) * (1.0 - brk)
        # A float32 recurrence backwards in time, one time step for all members at a time.
        delta_t, link_t = np.ascontiguousarray(delta.T), np.ascontiguousarray(link.T)
        adv_rows = np.zeros((n, members.size), dtype=np.float32)
        running = np.zeros(members.size, dtype=np.float32)
        for t in range(n - 1, -1, -1):
            running = delta_t[t] + link_t[t] * running
            adv_rows[t] = running
        adv = np.ascontiguousarray(adv_rows.T)
        return torch.from_numpy(adv), torch.from_numpy(adv + values), old_logp
