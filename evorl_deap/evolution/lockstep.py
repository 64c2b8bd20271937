"""The lockstep loops of an individual's life: every infancy at once, then one maturity.

Both run on a :class:`World`: rows of an environment (a
:class:`~evorl_deap.envs.RowPhysics` for the envs with numpy dynamics, a
:class:`~evorl_deap.envs.GymRows` of gymnasium instances for any other), reset from per-row
random streams and stepped one action per row. A population of one is the per-individual
evaluation; there is no second loop.

:func:`infancy_loop` trains every individual of a batch at once: one row per individual, each row
playing its own episodes back to back, its instinct ticked on it, and the learners stacked
(:class:`~evorl_deap.learners.StackedQ` updated with array indexing;
:class:`~evorl_deap.learners.StackedDQN`: one batched gradient step for every member that trains on
a lockstep; :class:`~evorl_deap.learners.StackedPPO`: one batched forward for all acting rows;
:class:`~evorl_deap.evolution.life.LiveLearners`: a user's own learners, one call per row). The
semi-MDP transition of :func:`~evorl_deap.learners.run_episode` is accumulated here, once, for every
row: a pending transition opens where the learner acts, sums ``gamma**k``-discounted rewards (0 in
rewardless states, which also take its feedback away) and closes at the row's next learner decision
or at its episode's end. Each member's ``finish`` runs when its own infancy ends (PPO trains on what
remains). An individual whose tree claims every step never asks its learner, so on row physics
(whose steps draw no randomness) its episodes run side by side as rows of their own.
:func:`maturity_loop` then runs ``population x eval_episodes`` greedy rows in one batch.

A lockstep pays a fixed number of numpy calls per step however few rows it has, and the
number of steps is that of the longest infancy, so narrow batches (a population split over
workers, a population of one) gain little from it. Tabular CartPole infancies therefore run
as plain-float loops, one member after another, on the member's slice of the stack (same
arithmetic, same draws; :mod:`~evorl_deap.evolution.cartpole_q`): the loop's narrow-width
strategy, not a second life.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from evorl_deap.bt import PopulationInstinct
from evorl_deap.envs import Binning, CartPolePhysics, RowPhysics
from evorl_deap.evolution.cartpole_q import cartpole_q_infancy
from evorl_deap.learners import StackedQ

__all__ = ["DefaultAction", "InfancyStats", "StackedGreedy", "TableGreedy", "World",
           "infancy_loop", "maturity_loop"]


@dataclass(frozen=True)
class World:
    """An environment as the loops see it."""

    #: The rows: :class:`~evorl_deap.envs.RowPhysics` or :class:`~evorl_deap.envs.GymRows`.
    rows: Any
    #: Episodes are truncated after this many steps.
    max_steps: int
    #: The env's cells (those of ``mask``); ``None`` when no infancy runs.
    binning: Binning | None = None
    #: The rewardless flag of every cell of ``binning``.
    mask: np.ndarray | None = None
    #: ``check(obs, where)`` raises on a NaN or infinite observation; ``None``: no check.
    check: Callable[[np.ndarray, str], None] | None = None


class InfancyStats:
    """Per-individual infancy totals."""

    def __init__(self, n: int) -> None:
        self.returns: list[list[float]] = [[] for _ in range(n)]
        self.steps = np.zeros(n, dtype=np.int64)
        self.instinct_steps = np.zeros(n, dtype=np.int64)


def infancy_loop(world: World, pinst: PopulationInstinct, stacked, key_of,
                 seeds: Sequence[int], episodes: int, stats: InfancyStats) -> None:
    """All infancies at once, episodes truncated at ``world.max_steps``.

    ``stacked`` is a :class:`~evorl_deap.learners.StackedQ`,
    :class:`~evorl_deap.learners.StackedDQN`, :class:`~evorl_deap.learners.StackedPPO` or
    :class:`~evorl_deap.evolution.life.LiveLearners`; ``key_of(obs, env_cells)`` turns observations
    into what its ``act`` and ``observe`` take (cells or observations). Member ``i``'s stream is
    ``default_rng(seeds[i])``. A member's ``finish`` is called after its last episode's
    ``end_episode``, as ``train`` does (at once for ``episodes == 0``).
    """
    if episodes == 0:
        stacked.finish(np.arange(len(seeds)))
        return
    rngs = [np.random.default_rng(s) for s in seeds]
    rows = world.rows
    total = np.flatnonzero(pinst.total) if isinstance(rows, RowPhysics) else np.zeros(0, int)
    if total.size:
        _claimed_infancies(world, pinst, stacked, total, rngs, episodes, stats)
    own = np.setdiff1d(np.arange(len(seeds)), total)
    if own.size == 0:
        return
    if (isinstance(stacked, StackedQ) and isinstance(rows, CartPolePhysics)
            and not rows.sutton_barto_reward):
        for m in own.tolist():
            stats.returns[m], stats.steps[m], stats.instinct_steps[m] = cartpole_q_infancy(
                rows, world.max_steps, pinst.instincts[m], stacked, m, world.binning,
                world.mask, rngs[m], episodes)
        return
    _Lockstep(world, pinst, stacked, key_of, own, rngs, episodes, stats).run()


def _claimed_infancies(world: World, pinst: PopulationInstinct, stacked, total: np.ndarray,
                       rngs, episodes: int, stats: InfancyStats) -> None:
    """The infancies of members whose tree claims every step: all episodes side by side
    (row physics only: their steps draw nothing from the stream)."""
    own = np.repeat(total, episodes)
    cols, obs = world.rows.reset([rngs[m] for m in own.tolist()])
    returns, steps, inst = _rollout(world, pinst, own, cols, obs, None)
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

    def __init__(self, world: World, pinst, stacked, key_of, own, rngs, episodes,
                 stats) -> None:
        self.rows, self.max_steps, self.stacked = world.rows, world.max_steps, stacked
        self.key_of, self.env_index, self.mask = key_of, world.binning.index_batch, world.mask
        self.check = world.check
        self.rngs, self.episodes, self.stats = rngs, episodes, stats
        n = own.size
        self.own = own
        self.cols, self.obs = self._reset(own)
        self.ticker = pinst.ticker(own, self.obs.shape[1])
        self.cells = key_of(self.obs, self.env_index(self.obs))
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

    def _reset(self, members: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cols, obs = self.rows.reset([self.rngs[m] for m in members.tolist()])
        if self.check is not None:
            self.check(obs, "infancy")
        return cols, obs

    def run(self) -> None:
        gamma, max_steps, check = self.stacked.gamma, self.max_steps, self.check
        while self.own.size:
            actions = self.ticker.decide(self.obs)
            claimed = actions >= 0
            silent = np.flatnonzero(~claimed)
            if silent.size:
                self._learner_acts(silent, actions)
            self.stats.instinct_steps[self.own] += claimed
            self.cols, terminated, self.obs, reward = self.rows.step(self.cols, actions)
            if check is not None:
                check(self.obs, "infancy")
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
            new_cols, new_obs = self._reset(self.own[again])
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


def _rollout(world: World, pinst: PopulationInstinct, own: np.ndarray, cols: np.ndarray,
             obs: np.ndarray, greedy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One episode per row, row ``r`` acted by member ``own[r]``: its instinct where it claims
    the step, else ``greedy(members, obs)``. No learning; observations of live rows are
    checked (``world.check``, as maturity).

    Finished rows keep being stepped (and ignored) until few enough are left to be worth
    dropping from the batch.

    :returns: per-row true returns, live steps and instinct-decided live steps.
    """
    rows, max_steps, check = world.rows, world.max_steps, world.check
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
        if check is not None:
            check(obs[alive], "maturity")
        actions = ticker.decide(obs)
        claimed = actions >= 0
        silent = np.flatnonzero(~claimed)
        if silent.size:
            actions[silent] = greedy(ticker.members[silent], obs[silent])
        steps += alive
        inst += claimed & alive
        cols, terminated, obs, reward = rows.step(cols, actions)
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


def maturity_loop(world: World, pinst: PopulationInstinct, greedy, seeds: Sequence[int],
                  episodes: int):
    """Greedy episodes of every individual side by side (``len(seeds) x episodes`` rows),
    each row's initial state as ``make_vec_env(env_id, episodes).reset(seed=seeds[i])``
    draws it.

    :param greedy: ``greedy(members, obs) -> actions`` where the instinct is silent
        (:class:`TableGreedy`, :class:`StackedGreedy`, :class:`DefaultAction`, or a live
        learners' ``act_batch``).
    :returns: ``(returns, steps, instinct_steps)``: ``(n, episodes)`` true returns and the
        per-individual counts of live steps and instinct-decided live steps.
    """
    n = len(seeds)
    own = np.repeat(np.arange(n), episodes)
    parts = [world.rows.vector_reset(s, episodes) for s in seeds]
    cols = np.concatenate([p[0] for p in parts], axis=1)
    obs = np.concatenate([p[1] for p in parts])
    returns, steps, inst = _rollout(world, pinst, own, cols, obs, greedy)
    return (returns.reshape(n, episodes), steps.reshape(n, episodes).sum(axis=1),
            inst.reshape(n, episodes).sum(axis=1))


class TableGreedy:
    """Greedy actions of frozen Q-tables: one argmax per cell, computed once."""

    def __init__(self, stacked: StackedQ) -> None:
        self.index = stacked.binning.index_batch
        self.best = stacked.q.argmax(axis=2)

    def __call__(self, members: np.ndarray, obs: np.ndarray) -> np.ndarray:
        return self.best[members, self.index(obs)]


class StackedGreedy:
    """Greedy actions of stacked networks."""

    def __init__(self, stacked) -> None:
        self.stacked = stacked

    def __call__(self, members: np.ndarray, obs: np.ndarray) -> np.ndarray:
        return self.stacked.act(members, obs, explore=False)


class DefaultAction:
    """EA-only: silent ticks take the default action."""

    def __init__(self, action: int) -> None:
        self.action = int(action)

    def __call__(self, members: np.ndarray, obs: np.ndarray) -> np.ndarray:
        return np.full(members.size, self.action, dtype=np.int64)
