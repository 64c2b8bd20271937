"""The lockstep loops of an individual's life: every infancy at once, then one maturity.

Both run on a :class:`World`: rows of an environment (a
:class:`~evorl_deap.envs.RowPhysics` for the envs with numpy dynamics, a
:class:`~evorl_deap.envs.GymRows` of gymnasium instances for any other), reset from per-row
random streams and stepped one action per row. A population of one is the per-individual
evaluation; there is no second loop.

:func:`infancy_loop` trains every individual of a batch at once: one row per individual, each row
playing its own episodes back to back, its instinct ticked on it, and the learners stacked. The
semi-MDP transition of :func:`~evorl_deap.learners.run_episode` is accumulated here, once, for every
row: a pending transition opens where the learner acts, sums ``gamma**k``-discounted rewards (0 in
rewardless states, which also take its feedback away) and closes at the row's next learner decision
or at its episode's end. Each member's ``finish`` runs when its own infancy ends (PPO trains on what
remains). An individual whose tree claims every step never asks its learner, so on row physics
(whose steps draw no randomness) its episodes run side by side as rows of their own.
:func:`maturity_loop` then runs ``population x eval_episodes`` greedy rows in one batch.
RL-only training is the same infancy: members whose tree is ``learn`` (nothing to tick), a mask
per member, calls that continue each member's stream, ``finish`` left to the end of the budget,
and ``on_episodes`` to score (or stop) a member at its own evaluation points mid-call.

A lockstep pays a fixed number of numpy calls per step however few rows it has, and the
number of steps is that of the longest infancy, so narrow batches (a population split over
workers, a population of one) gain little from it. Tabular CartPole infancies that end with
``finish`` therefore run as plain-float loops when fewer than :data:`PLAIN_FLOAT_ROWS` rows
need a learner, one member after another, on the member's slice of the stack (same arithmetic,
same draws; :mod:`~evorl_deap.evolution.cartpole_q`): the loop's narrow-width strategy, not a
second life.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from evorl_deap.bt import PopulationInstinct
from evorl_deap.envs import Binning, CartPolePhysics, RowPhysics
from evorl_deap.evolution.cartpole_q import cartpole_q_infancy
from evorl_deap.kernels import interruptible
from evorl_deap.learners import StackedQ

__all__ = ["PLAIN_FLOAT_ROWS", "InfancyStats", "World", "infancy_loop", "maturity_loop"]

#: Below this many rows, tabular CartPole infancies run as plain-float loops (docs/design.rst).
PLAIN_FLOAT_ROWS = 20


@dataclass(frozen=True)
class World:
    """An environment as the loops see it."""

    #: The rows: :class:`~evorl_deap.envs.RowPhysics` or :class:`~evorl_deap.envs.GymRows`.
    rows: Any
    #: Episodes are truncated after this many steps.
    max_steps: int
    #: The env's cells (those of ``mask``); ``None`` when no infancy runs.
    binning: Binning | None = None
    #: The rewardless flags of the cells of ``binning``: ``(cells,)``, or ``(members, cells)``.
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
                 rngs: Sequence[np.random.Generator], episodes, stats: InfancyStats, *,
                 finish: bool = True, on_episodes: Callable | None = None) -> None:
    """All infancies at once, episodes truncated at ``world.max_steps``.

    ``stacked`` is a :class:`~evorl_deap.learners.StackedQ`,
    :class:`~evorl_deap.learners.StackedDQN`, :class:`~evorl_deap.learners.StackedPPO` or
    :class:`~evorl_deap.evolution.life.LiveLearners`; ``key_of(obs, env_cells)`` turns observations
    into what its ``act`` and ``observe`` take (cells or observations). Member ``i`` draws its
    initial states from ``rngs[i]`` (the caller's generator, continued) and plays
    ``episodes[i]`` episodes (an int: as many for every member; 0: none).

    :param finish: call a member's ``finish`` after its last episode's ``end_episode``, as
        ``train`` does (at once for no episodes). ``False``: training goes on after this call
        (RL-only's blocks), so every member stays on the stack's numpy face, whose exploration
        stream a later call continues (the plain-float CartPole path takes a member's stream
        over for good).
    :param on_episodes: called as ``on_episodes(members)`` once the members whose episodes
        ended in a step have had their ``end_episode``; returns a bool per member: stop its
        infancy here (lockstep rows only: not on the paths that need a tree's claims).
    """
    counts = np.broadcast_to(np.asarray(episodes, dtype=np.int64), (len(rngs),))
    if (counts < 0).any():
        raise ValueError(f"episodes must be >= 0 for every member; got {episodes!r}")
    idle = counts == 0
    if finish and idle.any():
        stacked.finish(np.flatnonzero(idle))
    rows = world.rows
    claims = pinst.total & ~idle if isinstance(rows, RowPhysics) else np.zeros(idle.size, bool)
    total = np.flatnonzero(claims)
    if total.size:
        _claimed_infancies(world, pinst, stacked, total, rngs, counts[total], stats, finish)
    own = np.flatnonzero(~idle & ~claims)
    if own.size == 0:
        return
    if (own.size < PLAIN_FLOAT_ROWS and finish and isinstance(stacked, StackedQ)
            and isinstance(rows, CartPolePhysics) and not rows.sutton_barto_reward):
        for m in own.tolist():
            mask = world.mask if world.mask.ndim == 1 else world.mask[m]
            stats.returns[m], stats.steps[m], stats.instinct_steps[m] = cartpole_q_infancy(
                rows, world.max_steps, pinst.instincts[m], stacked, m, world.binning, mask,
                rngs[m], int(counts[m]))
        return
    _Lockstep(world, pinst, stacked, key_of, own, rngs, counts, stats, finish, on_episodes).run()


def _claimed_infancies(world: World, pinst: PopulationInstinct, stacked, total: np.ndarray,
                       rngs, counts: np.ndarray, stats: InfancyStats, finish: bool) -> None:
    """``counts[i]`` episodes of ``total[i]``, whose tree claims every step, all side by side
    (row physics only: their steps draw nothing from the stream)."""
    own = np.repeat(total, counts)
    cols, obs = world.rows.reset([rngs[m] for m in own.tolist()])
    returns, steps, inst = _rollout(world, pinst, own, cols, obs, None)
    bounds = np.cumsum(counts)[:-1]
    for m, ret, st, it in zip(total.tolist(), np.split(returns, bounds),
                              np.split(steps, bounds), np.split(inst, bounds)):
        stats.returns[m] = ret.tolist()
        stats.steps[m] = int(st.sum())
        stats.instinct_steps[m] = int(it.sum())
    for k in range(int(counts.max())):
        stacked.end_episode(total[counts > k])
    if finish:
        stacked.finish(total)


@interruptible
@njit(cache=True)
def _account(reward, masks, mask_row, cells, terminated, ep_t, ep_ret, acc, disc, tainted,
             gamma, max_steps):
    # One step of every row's bookkeeping, in place (episode step and return; the pending
    # transition's sum, discount and taint, 0 added in a rewardless cell) with the float
    # operations of ``acc += disc * where(rewardless, 0, reward)``, ``disc *= gamma``.
    # Returns the rows whose episode ended (terminated or truncated).
    done = np.zeros(reward.size, dtype=np.bool_)
    for r in range(reward.size):
        rewardless = masks[mask_row[r], cells[r]]
        ep_t[r] += 1
        ep_ret[r] += reward[r]
        acc[r] += disc[r] * (0.0 if rewardless else reward[r])
        disc[r] *= gamma
        tainted[r] |= rewardless
        done[r] = terminated[r] or ep_t[r] >= max_steps
    return np.flatnonzero(done)


class _Lockstep:
    """The lockstep infancy: one row per member, each playing its episodes back to back.

    Per row: the member (``own``), its episodes ``left``, its state and observation, its
    learner key (``cells``), the episode's step count and true return, and its pending semi-MDP
    transition (``p_cell``, ``p_act``, the discounted reward sum ``acc``, the discount
    ``disc``, and ``tainted``: the transition crossed a rewardless state). A row without a
    pending transition keeps ``disc`` 0, so the accumulation leaves its sum at 0 without a
    mask. When no instinct claims any state (RL-only's tree ``learn``), nothing is ticked
    (``ticker`` is ``None``) and the learner acts on every row.
    """

    _ROW_FIELDS = ("own", "mask_row", "left", "obs", "cells", "ep_t", "ep_ret", "pending",
                   "p_cell", "p_act", "acc", "disc", "tainted")

    def __init__(self, world: World, pinst, stacked, key_of, own, rngs, counts, stats,
                 finish: bool, on_episodes=None) -> None:
        self.rows, self.max_steps, self.stacked = world.rows, world.max_steps, stacked
        self.key_of, self.env_index, self.check = key_of, world.binning.index_batch, world.check
        self.masks = world.mask.reshape(-1, world.mask.shape[-1])
        self.rngs, self.stats, self.finish, self.on_episodes = rngs, stats, finish, on_episodes
        n = own.size
        self.own = own
        self.mask_row = own if world.mask.ndim == 2 else np.zeros_like(own)
        self.left = counts[own].copy()
        self.cols, self.obs = self._reset(own)
        ticker = pinst.ticker(own, self.obs.shape[1])
        self.ticker = None if ticker.silent else ticker
        self.cells = key_of(self.obs, self.env_index(self.obs))
        self.ep_t = np.zeros(n, dtype=np.int64)
        self.ep_ret = np.zeros(n)
        self.pending = np.zeros(n, dtype=bool)
        self.p_cell = np.zeros_like(self.cells)
        self.p_act = np.zeros(n, dtype=np.int64)
        self.acc = np.zeros(n)
        self.disc = np.zeros(n)
        self.tainted = np.zeros(n, dtype=bool)
        self.not_terminal = np.zeros(n, dtype=bool)

    def _reset(self, members: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cols, obs = self.rows.reset([self.rngs[m] for m in members.tolist()])
        if self.check is not None:
            self.check(obs, "infancy")
        return cols, obs

    def run(self) -> None:
        gamma, max_steps, check = self.stacked.gamma, self.max_steps, self.check
        while self.own.size:
            if self.ticker is None:
                actions = np.empty(self.own.size, dtype=np.int64)
                self._learner_acts(np.arange(self.own.size), actions)
            else:
                actions = self.ticker.decide(self.obs)
                claimed = actions >= 0
                silent = np.flatnonzero(~claimed)
                if silent.size:
                    self._learner_acts(silent, actions)
                self.stats.instinct_steps[self.own] += claimed
            self.cols, terminated, self.obs, reward = self.rows.step(self.cols, actions)
            if check is not None:
                check(self.obs, "infancy")
            ecells = self.env_index(self.obs)
            done = _account(reward, self.masks, self.mask_row, ecells, terminated, self.ep_t,
                            self.ep_ret, self.acc, self.disc, self.tainted, gamma, max_steps)
            self.cells = self.key_of(self.obs, ecells)
            if self.ticker is None:  # every row's learner acts at every step: close them all
                self._close(np.arange(self.own.size), terminated)
                self.pending[:] = False
            if done.size:
                self._end_episodes(done, terminated)

    def _learner_acts(self, silent: np.ndarray, actions: np.ndarray) -> None:
        """Rows the instinct leaves silent: close their pending transition, ask the learner."""
        ps = silent[self.pending[silent]]
        if ps.size:
            self._close(ps, self.not_terminal[:ps.size])
        cs = self.cells[silent]
        a = self.stacked.act(self.own[silent], cs, explore=True)
        actions[silent] = a
        self.pending[silent] = True
        self.p_cell[silent] = cs
        self.p_act[silent] = a
        self.acc[silent] = 0.0
        self.disc[silent] = 1.0
        self.tainted[silent] = False

    def _close(self, rows: np.ndarray, terminated: np.ndarray) -> None:
        """Hand the pending transitions of ``rows`` to the learner."""
        self.stacked.observe(self.own[rows], self.p_cell[rows], self.p_act[rows],
                             self.acc[rows], self.cells[rows], self.disc[rows], terminated,
                             ~self.tainted[rows])

    def _end_episodes(self, d: np.ndarray, terminated: np.ndarray) -> None:
        """Rows ``d`` ended an episode: close their transition, restart or drop them."""
        stacked, stats = self.stacked, self.stats
        pd = d[self.pending[d]]
        if pd.size:
            self._close(pd, terminated[pd])
        members = self.own[d]
        stacked.end_episode(members)
        for m, ret in zip(members.tolist(), self.ep_ret[d].tolist()):
            stats.returns[m].append(ret)
        stats.steps[members] += self.ep_t[d]
        self.left[d] -= 1
        finished = self.left[d] == 0
        if self.on_episodes is not None:
            finished |= self.on_episodes(members)
        any_finished = finished.any()
        if self.finish and any_finished:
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
        if any_finished:
            keep = np.ones(self.own.size, dtype=bool)
            keep[d[finished]] = False
            for name in self._ROW_FIELDS:
                setattr(self, name, getattr(self, name)[keep])
            self.cols = self.cols[:, keep]
            if self.ticker is not None:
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
        if ticker.silent:  # no instinct claims any state: the learner acts on every row
            actions, claimed = greedy(ticker.members, obs), False
        else:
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
        (:mod:`~evorl_deap.evolution.greedy`'s policies, or a live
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
