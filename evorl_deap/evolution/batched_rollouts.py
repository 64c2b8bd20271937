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
one member after another, on the member's slice of the stack (same arithmetic, same draws);
measured on this project's 2-core machine that is 2-3x faster than the lockstep at 10-30 rows.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from evorl_deap.bt import PopulationInstinct
from evorl_deap.envs import CartPolePhysics, RowPhysics
from evorl_deap.envs.cartpole import FORCE_MAG, observe_row, step_row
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
    own = np.flatnonzero(~pinst.total)
    if own.size == 0:
        return
    if (isinstance(stacked, StackedQ) and isinstance(physics, CartPolePhysics)
            and not physics.sutton_barto_reward):
        for m in own.tolist():
            _cartpole_q_row(physics, max_steps, pinst.instincts[m], stacked, m, env_binning,
                            mask, rngs[m], episodes, stats)
        return
    n = own.size
    cols, obs = physics.reset([rngs[m] for m in own.tolist()])
    ticker = pinst.ticker(own, obs.shape[1])
    env_index = env_binning.index_batch
    cells = key_of(obs, env_index(obs))
    ep_t = np.zeros(n, dtype=np.int64)
    ep_ret = np.zeros(n)
    pending = np.zeros(n, dtype=bool)
    p_cell = np.zeros_like(cells)
    p_act = np.zeros(n, dtype=np.int64)
    # Discounted reward sum and discount of each row's pending transition; a row without
    # one keeps discount 0, so the update below leaves its sum at 0 without a mask.
    acc = np.zeros(n)
    disc = np.zeros(n)
    tainted = np.zeros(n, dtype=bool)  # the pending transition crossed a rewardless state
    done_eps = np.zeros(len(seeds), dtype=np.int64)
    gamma = stacked.gamma
    not_terminal = np.zeros(n, dtype=bool)
    while own.size:
        actions = ticker.decide(obs)
        claimed = actions >= 0
        silent = np.flatnonzero(~claimed)
        if silent.size:
            ps = silent[pending[silent]]
            if ps.size:
                stacked.observe(own[ps], p_cell[ps], p_act[ps], acc[ps], cells[ps], disc[ps],
                                not_terminal[:ps.size], ~tainted[ps])
            cs = cells[silent]
            a = stacked.act(own[silent], cs, explore=True)
            actions[silent] = a
            pending[silent] = True
            p_cell[silent] = cs
            p_act[silent] = a
            acc[silent] = 0.0
            disc[silent] = 1.0
            tainted[silent] = False
        stats.instinct_steps[own] += claimed
        cols, terminated, obs, reward = physics.step(cols, actions)
        ep_t += 1
        ecells = env_index(obs)
        rewardless = mask[ecells]
        ep_ret += reward
        acc += disc * np.where(rewardless, 0.0, reward)
        disc *= gamma
        tainted |= rewardless
        cells = key_of(obs, ecells)
        done = terminated | (ep_t >= max_steps)
        if not done.any():
            continue
        d = np.flatnonzero(done)
        pd = d[pending[d]]
        if pd.size:
            stacked.observe(own[pd], p_cell[pd], p_act[pd], acc[pd], cells[pd], disc[pd],
                            terminated[pd], ~tainted[pd])
        members = own[d]
        stacked.end_episode(members)
        for row, m in zip(d.tolist(), members.tolist()):
            stats.returns[m].append(float(ep_ret[row]))
        stats.steps[members] += ep_t[d]
        done_eps[members] += 1
        finished = done_eps[members] >= episodes
        if finished.any():
            stacked.finish(members[finished])
        again = d[~finished]
        if again.size:
            new_cols, new_obs = physics.reset([rngs[m] for m in own[again].tolist()])
            cols[:, again] = new_cols
            obs[again] = new_obs
            cells[again] = key_of(new_obs, env_index(new_obs))
            ep_t[again] = 0
            ep_ret[again] = 0.0
            pending[again] = False
            disc[again] = 0.0
        if finished.any():
            keep = np.ones(own.size, dtype=bool)
            keep[d[finished]] = False
            own, cols, obs, cells = own[keep], cols[:, keep], obs[keep], cells[keep]
            ep_t, ep_ret, pending = ep_t[keep], ep_ret[keep], pending[keep]
            p_cell, p_act, acc, disc = p_cell[keep], p_act[keep], acc[keep], disc[keep]
            tainted = tainted[keep]
            ticker = ticker.select(keep)


class _ScalarQ:
    """One member's slice of a :class:`StackedQ` as plain floats."""

    def __init__(self, stacked: StackedQ, m: int, env_binning) -> None:
        self.q = stacked.q[m].reshape(-1).tolist()
        self.visits = stacked.visits[m].reshape(-1).tolist()
        self.uniform = stacked.stream(m)
        self.n_actions = stacked.n_actions
        self.gamma = stacked.gamma
        self.lr = float(stacked.config.learning_rate)
        self.skip = stacked.config.rewardless == "skip"
        #: Cells of the table (``None``: the env's cells).
        self.index = None if stacked.binning == env_binning else stacked.binning.index_values

    def write(self, stacked: StackedQ, m: int) -> None:
        shape = stacked.q[m].shape
        stacked.q[m] = np.array(self.q).reshape(shape)
        stacked.visits[m] = np.array(self.visits).reshape(shape)


def _cartpole_q_row(physics: CartPolePhysics, max_steps: int, instinct, stacked: StackedQ,
                    m: int, env_binning, mask: np.ndarray, rng: np.random.Generator,
                    episodes: int, stats: InfancyStats) -> None:
    """One tabular CartPole infancy as a plain Python loop over floats.

    The lockstep costs a fixed number of numpy calls per step whatever the number of rows,
    and an infancy's episodes follow each other, so a narrow batch pays that cost for every
    step of the longest infancy; one row in plain floats costs a few microseconds per step.
    The physics are :func:`~evorl_deap.envs.cartpole.step_row` (which the batched step also
    is), observations are rounded to float32 as the env returns them, cells are
    ``Binning.index``'s, the instinct runs its scalar face, and the member's table, counts,
    age, epsilon and random numbers are those of ``stacked``.
    """
    table = _ScalarQ(stacked, m, env_binning)
    rewardless = mask.tolist()
    steps = inst_steps = 0
    for _ in range(episodes):
        state = physics.reset_rows([rng])[0].tolist()
        t, claimed = _cartpole_q_episode(instinct.scalar_tick, table, float(stacked.epsilon[m]),
                                         state, env_binning.index_values, rewardless,
                                         max_steps)
        stacked.end_episode(np.array([m]))
        stats.returns[m].append(float(t))  # CartPole's reward is 1 per step
        steps += t
        inst_steps += claimed
    table.write(stacked, m)
    stats.steps[m] = steps
    stats.instinct_steps[m] = inst_steps


def _cartpole_q_episode(tick, table: _ScalarQ, eps: float, state, env_index, rewardless,
                        max_steps: int) -> tuple[int, int]:
    """One episode of :func:`_cartpole_q_row`: ``(steps, instinct-decided steps)``."""
    q, visits, n_actions, uniform = table.q, table.visits, table.n_actions, table.uniform
    gamma, lr, skip, q_index = table.gamma, table.lr, table.skip, table.index
    x, x_dot, theta, theta_dot = state
    obs = observe_row(x, x_dot, theta, theta_dot)
    base = (env_index(obs) if q_index is None else q_index(obs)) * n_actions
    pending = feedback = False
    p_slot = 0
    acc = disc = 0.0
    t = inst_steps = 0
    while True:
        decision = tick(*obs)
        if decision < 0:
            row = q[base:base + n_actions]
            if pending and (feedback or not skip):
                q[p_slot] += lr * (acc + disc * max(row) - q[p_slot])
                visits[p_slot] += 1.0
                row = q[base:base + n_actions]
            if uniform() < eps:
                action = int(uniform() * n_actions)
            else:
                action = row.index(max(row))
            pending = feedback = True
            p_slot, acc, disc = base + action, 0.0, 1.0
        else:
            action = decision
            inst_steps += 1
        x, x_dot, theta, theta_dot, terminated = step_row(
            x, x_dot, theta, theta_dot, FORCE_MAG if action == 1 else -FORCE_MAG)
        t += 1
        obs = observe_row(x, x_dot, theta, theta_dot)
        ecell = env_index(obs)
        if pending:
            if rewardless[ecell]:
                feedback = False
            else:
                acc += disc * 1.0
            disc *= gamma
        base = (ecell if q_index is None else q_index(obs)) * n_actions
        if terminated or t >= max_steps:
            break
    if pending and (feedback or not skip):
        target = acc if terminated else acc + disc * max(q[base:base + n_actions])
        q[p_slot] += lr * (target - q[p_slot])
        visits[p_slot] += 1.0
    return t, inst_steps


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
