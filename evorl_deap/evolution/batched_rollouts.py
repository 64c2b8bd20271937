"""The lockstep loops of the population-batched evaluation: infancy and maturity.

:func:`infancy_loop` trains every individual of a batch at once: one environment row per
individual, each row playing its own episodes back to back, its instinct ticked on it, and the
learners stacked (:class:`~evorl_deap.learners.batched_q.StackedQ` updated with array indexing;
:class:`~evorl_deap.learners.batched_nets.StackedDQN`: one batched gradient step for every
member that trains on a lockstep; :class:`~evorl_deap.learners.batched_ppo.StackedPPO`: one
batched forward for all acting rows, and the members whose rollouts fill on the same lockstep
update together). Each member's ``finish`` runs when its own infancy ends (PPO trains on what
remains). An individual whose tree claims every step never asks its learner, so its episodes
run side by side as rows of their own. :func:`maturity_loop` then runs
``population x eval_episodes`` greedy rows in one batch. :func:`single_infancy` is the
per-individual infancy for learners that have no stacked form.

A lockstep pays a fixed number of numpy calls per step however few rows it has, and the
number of steps is that of the longest infancy, so narrow batches (a population split over
workers) gain little from it. Tabular CartPole infancies therefore run as plain-float loops,
one member after another, on the member's slice of the stack (same arithmetic, same draws;
:mod:`~evorl_deap.evolution.cartpole_q`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from evorl_deap.bt import PopulationInstinct
from evorl_deap.envs import CartPolePhysics, RowPhysics
from evorl_deap.evolution.cartpole_q import cartpole_q_infancy
from evorl_deap.evolution.evaluate import infancy
from evorl_deap.learners.batched_q import StackedQ

__all__ = ["InfancyStats", "infancy_loop", "maturity_loop", "single_infancy"]


class InfancyStats:
    """Per-individual infancy totals."""

    def __init__(self, n: int) -> None:
        self.returns: list[list[float]] = [[] for _ in range(n)]
        self.steps = np.zeros(n, dtype=np.int64)
        self.instinct_steps = np.zeros(n, dtype=np.int64)


def single_infancy(instinct, learned, learner, env_id, rewardless, mask_seed, bins, ranges,
                   infancy_seed, learner_seed, episodes, stats: InfancyStats, i: int):
    """One individual's infancy on its own env; returns the live learner.

    As in the batched tabular infancy, the env is seeded once (by ``train``'s first reset) and
    its stream continues across the episodes.
    """
    live, episodes_run = infancy(instinct, learned, learner, env_id, episodes,
                                 rewardless=rewardless, infancy_seed=infancy_seed,
                                 learner_seed=learner_seed, mask_seed=mask_seed, bins=bins,
                                 ranges=ranges)
    stats.returns[i] = [e.true_return for e in episodes_run]
    stats.steps[i] = sum(e.steps for e in episodes_run)
    stats.instinct_steps[i] = sum(e.instinct_steps for e in episodes_run)
    return live


def infancy_loop(physics: RowPhysics, max_steps: int, pinst: PopulationInstinct, stacked,
                 key_of, env_binning, mask: np.ndarray, seeds: Sequence[int], episodes: int,
                 stats: InfancyStats) -> None:
    """All infancies at once (the runner's semi-MDP, row by row), episodes truncated at
    ``max_steps``.

    ``stacked`` is a :class:`~evorl_deap.learners.batched_q.StackedQ`,
    :class:`~evorl_deap.learners.batched_nets.StackedDQN` or
    :class:`~evorl_deap.learners.batched_ppo.StackedPPO`; ``key_of(obs, env_cells)`` turns
    observations into what its ``act`` and ``observe`` take (cells or observations). A
    member's ``finish`` is called after its last episode's ``end_episode``, as ``train``
    does.

    A member whose tree claims every step never asks its learner, so its episodes do not
    depend on each other: they run side by side, their initial states drawn in order from
    the member's stream. The other members run one row each, in lockstep, each row playing
    its member's episodes back to back.
    """
    rngs = [np.random.default_rng(s) for s in seeds]
    total = np.flatnonzero(pinst.total)
    if total.size:
        _claimed_infancies(physics, max_steps, pinst, stacked, total, rngs, episodes, stats)
    own = np.flatnonzero(~pinst.total)
    if own.size == 0:
        return
    if (isinstance(stacked, StackedQ) and isinstance(physics, CartPolePhysics)
            and not physics.sutton_barto_reward):
        for m in own.tolist():
            stats.returns[m], stats.steps[m], stats.instinct_steps[m] = cartpole_q_infancy(
                physics, max_steps, pinst.instincts[m], stacked, m, env_binning, mask,
                rngs[m], episodes)
        return
    _Lockstep(physics, max_steps, pinst, stacked, key_of, env_binning.index_batch, mask,
              own, rngs, episodes, stats).run()


def _claimed_infancies(physics: RowPhysics, max_steps: int, pinst: PopulationInstinct,
                       stacked, total: np.ndarray, rngs, episodes: int,
                       stats: InfancyStats) -> None:
    """The infancies of members whose tree claims every step: all episodes side by side."""
    own = np.repeat(total, episodes)
    cols, obs = physics.reset([rngs[m] for m in own.tolist()])
    returns, steps, inst = _rollout(physics, max_steps, pinst, own, cols, obs, None)
    for m, ret, st, it in zip(total.tolist(), returns.reshape(-1, episodes),
                              steps.reshape(-1, episodes), inst.reshape(-1, episodes)):
        stats.returns[m] = ret.tolist()
        stats.steps[m] = int(st.sum())
        stats.instinct_steps[m] = int(it.sum())
    for _ in range(episodes):
        stacked.end_episode(total)
    stacked.finish(total)


class _Lockstep:
    """The lockstep infancy: one row per member, each playing its episodes back to back.

    Per row: the member (``own``), its state and observation, its learner key (``cells``),
    the episode's step count and true return, and its pending semi-MDP transition (``p_cell``,
    ``p_act``, the discounted reward sum ``acc``, the discount ``disc``, and ``tainted``: the
    transition crossed a rewardless state). A row without a pending transition keeps
    ``disc`` 0, so the accumulation leaves its sum at 0 without a mask.
    """

    _ROW_FIELDS = ("own", "obs", "cells", "ep_t", "ep_ret", "pending", "p_cell", "p_act",
                   "acc", "disc", "tainted")

    def __init__(self, physics, max_steps, pinst, stacked, key_of, env_index, mask, own,
                 rngs, episodes, stats) -> None:
        self.physics, self.max_steps, self.stacked = physics, max_steps, stacked
        self.key_of, self.env_index, self.mask = key_of, env_index, mask
        self.rngs, self.episodes, self.stats = rngs, episodes, stats
        n = own.size
        self.own = own
        self.cols, self.obs = physics.reset([rngs[m] for m in own.tolist()])
        self.ticker = pinst.ticker(own, self.obs.shape[1])
        self.cells = key_of(self.obs, env_index(self.obs))
        self.ep_t = np.zeros(n, dtype=np.int64)
        self.ep_ret = np.zeros(n)
        self.pending = np.zeros(n, dtype=bool)
        self.p_cell = np.zeros_like(self.cells)
        self.p_act = np.zeros(n, dtype=np.int64)
        self.acc = np.zeros(n)
        self.disc = np.zeros(n)
        self.tainted = np.zeros(n, dtype=bool)
        self.done_eps = np.zeros(len(rngs), dtype=np.int64)
        self.not_terminal = np.zeros(n, dtype=bool)

    def run(self) -> None:
        gamma, max_steps = self.stacked.gamma, self.max_steps
        while self.own.size:
            actions = self.ticker.decide(self.obs)
            claimed = actions >= 0
            silent = np.flatnonzero(~claimed)
            if silent.size:
                self._learner_acts(silent, actions)
            self.stats.instinct_steps[self.own] += claimed
            self.cols, terminated, self.obs, reward = self.physics.step(self.cols, actions)
            self.ep_t += 1
            ecells = self.env_index(self.obs)
            rewardless = self.mask[ecells]
            self.ep_ret += reward
            self.acc += self.disc * np.where(rewardless, 0.0, reward)
            self.disc *= gamma
            self.tainted |= rewardless
            self.cells = self.key_of(self.obs, ecells)
            done = terminated | (self.ep_t >= max_steps)
            if done.any():
                self._end_episodes(np.flatnonzero(done), terminated)

    def _learner_acts(self, silent: np.ndarray, actions: np.ndarray) -> None:
        """Rows the instinct leaves silent: close their pending transition, ask the learner."""
        ps = silent[self.pending[silent]]
        if ps.size:
            self.stacked.observe(self.own[ps], self.p_cell[ps], self.p_act[ps], self.acc[ps],
                                 self.cells[ps], self.disc[ps], self.not_terminal[:ps.size],
                                 ~self.tainted[ps])
        cs = self.cells[silent]
        a = self.stacked.act(self.own[silent], cs, explore=True)
        actions[silent] = a
        self.pending[silent] = True
        self.p_cell[silent] = cs
        self.p_act[silent] = a
        self.acc[silent] = 0.0
        self.disc[silent] = 1.0
        self.tainted[silent] = False

    def _end_episodes(self, d: np.ndarray, terminated: np.ndarray) -> None:
        """Rows ``d`` ended an episode: close their transition, restart or drop them."""
        stacked, stats = self.stacked, self.stats
        pd = d[self.pending[d]]
        if pd.size:
            stacked.observe(self.own[pd], self.p_cell[pd], self.p_act[pd], self.acc[pd],
                            self.cells[pd], self.disc[pd], terminated[pd], ~self.tainted[pd])
        members = self.own[d]
        stacked.end_episode(members)
        for row, m in zip(d.tolist(), members.tolist()):
            stats.returns[m].append(float(self.ep_ret[row]))
        stats.steps[members] += self.ep_t[d]
        self.done_eps[members] += 1
        finished = self.done_eps[members] >= self.episodes
        if finished.any():
            stacked.finish(members[finished])
        again = d[~finished]
        if again.size:
            new_cols, new_obs = self.physics.reset([self.rngs[m]
                                                    for m in self.own[again].tolist()])
            self.cols[:, again] = new_cols
            self.obs[again] = new_obs
            self.cells[again] = self.key_of(new_obs, self.env_index(new_obs))
            self.ep_t[again] = 0
            self.ep_ret[again] = 0.0
            self.pending[again] = False
            self.disc[again] = 0.0
        if finished.any():
            keep = np.ones(self.own.size, dtype=bool)
            keep[d[finished]] = False
            for name in self._ROW_FIELDS:
                setattr(self, name, getattr(self, name)[keep])
            self.cols = self.cols[:, keep]
            self.ticker = self.ticker.select(keep)


def _rollout(physics: RowPhysics, max_steps: int, pinst: PopulationInstinct, own: np.ndarray,
             cols: np.ndarray, obs: np.ndarray,
             greedy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One episode per row, row ``r`` acted by member ``own[r]``: its instinct where it claims
    the step, else ``greedy(members, obs)``. No learning.

    Finished rows keep being stepped (and ignored) until few enough are left to be worth
    dropping from the batch.

    :returns: per-row true returns, live steps and instinct-decided live steps.
    """
    total = own.size
    out_ret = np.zeros(total)
    out_steps = np.zeros(total, dtype=np.int64)
    out_inst = np.zeros(total, dtype=np.int64)
    row_id = np.arange(total)
    ret = np.zeros(total)
    steps = np.zeros(total, dtype=np.int64)
    inst = np.zeros(total, dtype=np.int64)
    alive = np.ones(total, dtype=bool)
    ticker = pinst.ticker(own, obs.shape[1])
    t = 0
    while True:
        actions = ticker.decide(obs)
        claimed = actions >= 0
        silent = np.flatnonzero(~claimed)
        if silent.size:
            actions[silent] = greedy(ticker.members[silent], obs[silent])
        steps += alive
        inst += claimed & alive
        cols, terminated, obs, reward = physics.step(cols, actions)
        ret += reward * alive
        t += 1
        if t >= max_steps:
            break
        alive &= ~terminated
        live = int(np.count_nonzero(alive))
        if live == 0:
            break
        if live < 0.6 * alive.size:
            gone = ~alive
            out_ret[row_id[gone]] = ret[gone]
            out_steps[row_id[gone]] = steps[gone]
            out_inst[row_id[gone]] = inst[gone]
            row_id, ret, steps, inst = row_id[alive], ret[alive], steps[alive], inst[alive]
            cols, obs = cols[:, alive], obs[alive]
            ticker = ticker.select(alive)
            alive = alive[alive]
    out_ret[row_id] = ret
    out_steps[row_id] = steps
    out_inst[row_id] = inst
    return out_ret, out_steps, out_inst


def maturity_loop(physics: RowPhysics, max_steps: int, pinst: PopulationInstinct,
                  stacked: StackedQ | None, agents, seeds: Sequence[int], episodes: int,
                  default_action: int):
    """Greedy episodes of every individual side by side (``len(seeds) x episodes`` rows),
    each row's initial state as ``make_vec_env(env_id, episodes).reset(seed=seeds[i])``
    draws it.

    :returns: ``(returns, steps, instinct_steps)``: ``(n, episodes)`` true returns and the
        per-individual counts of live steps and instinct-decided live steps.
    """
    n = len(seeds)
    own = np.repeat(np.arange(n), episodes)
    parts = [physics.vector_reset(s, episodes) for s in seeds]
    cols = np.concatenate([p[0] for p in parts], axis=1)
    obs = np.concatenate([p[1] for p in parts])
    if isinstance(stacked, StackedQ):
        greedy = _TableGreedy(stacked)
    elif stacked is not None:
        greedy = _StackedGreedy(stacked)
    elif agents is not None:
        greedy = _AgentsGreedy(agents)
    else:
        greedy = _DefaultAction(default_action)
    returns, steps, inst = _rollout(physics, max_steps, pinst, own, cols, obs, greedy)
    return (returns.reshape(n, episodes), steps.reshape(n, episodes).sum(axis=1),
            inst.reshape(n, episodes).sum(axis=1))


class _TableGreedy:
    """Greedy actions of frozen Q-tables: one argmax per cell, computed once."""

    def __init__(self, stacked: StackedQ) -> None:
        self.index = stacked.binning.index_batch
        self.best = stacked.q.argmax(axis=2)

    def __call__(self, members: np.ndarray, obs: np.ndarray) -> np.ndarray:
        return self.best[members, self.index(obs)]


class _StackedGreedy:
    """Greedy actions of stacked networks."""

    def __init__(self, stacked) -> None:
        self.stacked = stacked

    def __call__(self, members: np.ndarray, obs: np.ndarray) -> np.ndarray:
        return self.stacked.act(members, obs, explore=False)


class _AgentsGreedy:
    """Greedy actions of live learners, each on its own rows (``members`` sorted)."""

    def __init__(self, agents) -> None:
        self.agents = agents

    def __call__(self, members: np.ndarray, obs: np.ndarray) -> np.ndarray:
        out = np.empty(members.size, dtype=np.int64)
        bounds = np.flatnonzero(np.diff(members)) + 1
        starts = [0, *bounds.tolist()]
        ends = [*bounds.tolist(), members.size]
        for s, e in zip(starts, ends):
            out[s:e] = self.agents[int(members[s])].act_batch(obs[s:e])
        return out


class _DefaultAction:
    """EA-only: silent ticks take the default action."""

    def __init__(self, action: int) -> None:
        self.action = int(action)

    def __call__(self, members: np.ndarray, obs: np.ndarray) -> np.ndarray:
        return np.full(members.size, self.action, dtype=np.int64)
