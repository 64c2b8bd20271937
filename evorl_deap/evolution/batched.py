"""Population-batched evaluation: every individual's infancy in lockstep, then one maturity.

:func:`evaluate_population` gives the results of :func:`~evorl_deap.evolution.evaluate.evaluate`
for many individuals at once. Infancy runs one environment row per individual: each row plays
its own episodes back to back, its instinct is ticked on it, and the tabular learners of all
rows live in one :class:`~evorl_deap.learners.batched_q.StackedQ`, updated with array
indexing. An individual whose tree claims every step never asks its learner, so its episodes
run side by side as rows of their own. Maturity then runs ``population x eval_episodes`` rows
in one batch.

A lockstep pays a fixed number of numpy calls per step however few rows it has, and the
number of steps is that of the longest infancy, so narrow batches (a population split over
workers) gain little from it. Tabular CartPole infancies therefore run as plain-float loops,
one member after another, on the member's slice of the stack (same arithmetic, same draws);
measured on this project's 2-core machine that is 2-3x faster than the lockstep at 10-30 rows.

The one idea: every row draws its randomness from its own individual's seed, through the same
generators the per-individual path uses (the infancy env's resets, the learner's epsilon
draws, the maturity env's initial states), and the batched physics equal gymnasium's bit for
bit. So a result depends only on the individual and its seed, never on the split of the
population into batches, and for tabular Q it is *identical* to the per-individual path: the
library's ``train`` on ``make_env`` followed by ``maturity``, with the infancy env seeded once
and its stream continuing from episode to episode.

DQN and PPO learners are stacked the same way
(:class:`~evorl_deap.learners.batched_nets.StackedDQN`: one batched gradient step for every
member that trains on a lockstep; :class:`~evorl_deap.learners.batched_ppo.StackedPPO`: one
batched forward for all acting rows, and the members whose rollouts fill on the same lockstep
update together); their results agree with the per-individual path to float rounding. Each
member's ``finish`` runs when its own infancy ends (PPO trains on what remains).
Batched physics exist for CartPole-v0/v1, Acrobot-v1 and MountainCar-v0; any other id falls
back to the per-individual path.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from evorl_deap.bt import compile_bt
from evorl_deap.envs import cartpole, make_env
from evorl_deap.envs.acrobot import AcrobotVectorEnv
from evorl_deap.envs.cartpole import CartPoleVectorEnv
from evorl_deap.envs.cartpole import reset_batch as cartpole_reset
from evorl_deap.envs.mountaincar import MountainCarVectorEnv
from evorl_deap.evolution.evaluate import (
    EvaluationError,
    EvaluationResult,
    _evaluate,
    _reward_threshold,
    infancy,
)
from evorl_deap.evolution.seeding import derive_seed
from evorl_deap.learners import DQNLearner, PPOLearner, QLearner
from evorl_deap.learners.batched_nets import StackedDQN
from evorl_deap.learners.batched_ppo import StackedPPO
from evorl_deap.learners.batched_q import StackedQ

__all__ = ["BATCHED_ENV_IDS", "PopulationInstinct", "evaluate_chunk", "evaluate_population"]

_PHYSICS = {
    "CartPole-v0": CartPoleVectorEnv,
    "CartPole-v1": CartPoleVectorEnv,
    "Acrobot-v1": AcrobotVectorEnv,
    "MountainCar-v0": MountainCarVectorEnv,
}
#: Environment ids with batched physics; others are evaluated one individual at a time.
BATCHED_ENV_IDS: tuple[str, ...] = tuple(_PHYSICS)

# The compiled instinct's batched face falls back to other code paths above these sizes
# (bt.compile's _MAX_TABLE_BITS and _MAX_BATCH_HEIGHT); such trees are ticked on their own.
_MAX_TABLE_BITS = 16
_MAX_BATCH_HEIGHT = 300


class PopulationInstinct:
    """The batched ticks of many instincts at once: row ``r`` is ticked by ``members[r]``.

    Each :class:`~evorl_deap.bt.compile.Instinct` turns a batch into condition bits (one
    strict comparison per distinct condition) and looks its decision up in a table; here the
    conditions of all members are padded to one width and the tables concatenated, so a
    mixed batch costs a few numpy calls instead of one call per member. Results equal
    ``instincts[m].batch(obs)`` row for row.

    :param instincts: compiled instincts of one pset.
    """

    def __init__(self, instincts: Sequence[Any]) -> None:
        self.instincts = list(instincts)
        n = len(self.instincts)
        own = [i for i, inst in enumerate(self.instincts)
               if inst.n_conditions <= _MAX_TABLE_BITS
               and inst._root.height <= _MAX_BATCH_HEIGHT]
        self.alone = np.ones(n, dtype=bool)
        self.alone[own] = False
        width = max([self.instincts[i].n_conditions for i in own], default=0)
        self.width = 8 if width <= 8 else 16
        self.feat = np.zeros((n, self.width), dtype=np.intp)
        self.sign = {t: np.ones((n, self.width), dtype=t) for t in (np.float32, np.float64)}
        self.bound = {t: np.full((n, self.width), -np.inf, dtype=t)
                      for t in (np.float32, np.float64)}
        self.offset = np.zeros(n, dtype=np.int64)
        #: Members whose tree claims every step (the learner is never asked).
        self.total = np.zeros(n, dtype=bool)
        tables = []
        start = 0
        for i in own:
            inst = self.instincts[i]
            m = inst.n_conditions
            # The compiled instinct's own condition arrays (bt.compile), so both faces share
            # one definition of each comparison.
            self.feat[i, :m] = inst._feat[:m]
            for t in (np.float32, np.float64):
                self.sign[t][i, :m] = inst._signs[t][:m]
                self.bound[t][i, :m] = inst._bounds[t][:m]
            table = inst._lookup()
            self.total[i] = bool((table >= 0).all())
            tables.append(table)
            self.offset[i] = start
            start += len(table)
        self.table = np.concatenate(tables) if tables else np.zeros(1, dtype=np.int64)

    def ticker(self, members: np.ndarray, n_features: int) -> _Ticker:
        """A ticker for a fixed assignment of rows to members (cheap to tick every step)."""
        return _Ticker(self, np.asarray(members, dtype=np.int64), n_features)

    def batch(self, obs: np.ndarray, members: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(actions, claimed)`` for ``obs`` of shape ``(n, n_features)``, row ``r`` ticked by
        instinct ``members[r]`` (``-1`` and ``False`` where the learner decides)."""
        arr = np.asarray(obs)
        if arr.ndim != 2:
            raise ValueError(f"obs must have shape (n, n_features); got {arr.shape}")
        actions = self.ticker(members, arr.shape[1]).decide(arr)
        return actions, actions >= 0


class _Ticker:
    """:class:`PopulationInstinct` with each row's condition arrays gathered once."""

    def __init__(self, pop: PopulationInstinct, members: np.ndarray, n_features: int) -> None:
        self.pop = pop
        self.members = members
        self.n_features = n_features
        rows = members.size
        w = pop.width
        self._idx = (np.arange(rows, dtype=np.intp)[:, None] * n_features
                     + pop.feat[members]).reshape(-1)
        self._sign = {t: v[members] for t, v in pop.sign.items()}
        self._bound = {t: v[members] for t, v in pop.bound.items()}
        self._offset = pop.offset[members]
        self._shape = (rows, w)
        alone = pop.alone[members]
        self._alone = [(int(m), np.flatnonzero(members == m))
                       for m in np.unique(members[alone]).tolist()]

    def select(self, keep: np.ndarray) -> _Ticker:
        """The ticker of the rows where ``keep`` is True, in order."""
        return _Ticker(self.pop, self.members[keep], self.n_features)

    def decide(self, obs: np.ndarray) -> np.ndarray:
        """Actions of every row (``-1``: the learner decides)."""
        if obs.dtype != np.float32 and obs.dtype != np.float64:
            obs = obs.astype(np.float64)
        dtype = obs.dtype.type
        values = np.ascontiguousarray(obs).reshape(-1).take(self._idx).reshape(self._shape)
        values *= self._sign[dtype]
        bits = values < self._bound[dtype]
        codes = np.packbits(bits, axis=1, bitorder="little")
        codes = codes[:, 0] if self.pop.width == 8 else codes.view("<u2")[:, 0]
        actions = self.pop.table.take(self._offset + codes)
        for m, rows in self._alone:
            actions[rows] = self.pop.instincts[m].batch(obs[rows])[0]
        return actions


class _Physics:
    """The batched dynamics of one env id, driven row by row (rows reset when they choose)."""

    def __init__(self, env_id: str) -> None:
        spec = gym.spec(env_id)
        self.env_id = env_id
        self.max_steps = int(spec.max_episode_steps)
        self._env = _PHYSICS[env_id](1, max_episode_steps=self.max_steps, **spec.kwargs)
        self.low, self.high = self._env._default_bounds
        #: CartPole with its default reward: tabular infancies run as scalar loops.
        self.scalar_cartpole = (isinstance(self._env, CartPoleVectorEnv)
                                and not self._env.sutton_barto_reward)

    def reset(self, rngs: Sequence[np.random.Generator]) -> tuple[np.ndarray, np.ndarray]:
        """``(cols, obs)`` of fresh rows, one per generator, each drawn as the reference env."""
        rows = self._env._reset_rows(list(rngs), self.low, self.high)
        return np.array(rows.T, dtype=np.float64, order="C"), self._env._observe_rows(rows)

    def maturity_reset(self, seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The ``n`` initial rows that ``make_vec_env(env_id, n).reset(seed=seed)`` draws."""
        if isinstance(self._env, CartPoleVectorEnv):
            # gymnasium's CartPoleVectorEnv: one generator, one (4, n) block.
            rows = cartpole_reset(np.random.default_rng(seed), n, self.low, self.high)
        else:
            rows = self._env._reset_rows(
                [np.random.default_rng(seed + j) for j in range(n)], self.low, self.high
            )
        return np.array(rows.T, dtype=np.float64, order="C"), self._env._observe_rows(rows)

    def step(self, cols: np.ndarray, actions: np.ndarray):
        """``(cols, terminated, obs, reward)`` of one step of every row."""
        cols, terminated, obs = self._env._step_cols(cols, actions)
        return cols, terminated, obs, self._env._reward(terminated)


def _check_settings(newborns, seeds, infancy_episodes, eval_episodes, rewardless) -> None:
    if isinstance(infancy_episodes, bool) or int(infancy_episodes) != infancy_episodes \
            or infancy_episodes < 0:
        raise ValueError(f"infancy_episodes must be an integer >= 0; got {infancy_episodes!r}")
    if isinstance(eval_episodes, bool) or int(eval_episodes) != eval_episodes \
            or eval_episodes < 1:
        raise ValueError(f"eval_episodes must be an integer >= 1; got {eval_episodes!r}")
    if not 0.0 <= rewardless <= 1.0:
        raise ValueError(f"rewardless must be in [0, 1]; got {rewardless!r}")
    if len(seeds) != len(newborns):
        raise ValueError(f"seeds must have one entry per newborn ({len(newborns)}); got "
                         f"{len(seeds)}")


def _tag(exc: BaseException, member: int) -> BaseException:
    """Mark ``exc`` as raised by batch member ``member`` (read by :func:`evaluate_chunk`)."""
    exc.member = member  # type: ignore[attr-defined]
    return exc


def evaluate_population(
    newborns: Sequence[Any],
    seeds: Sequence[int | None],
    *,
    pset,
    env_id: str,
    learner=None,
    rewardless: float = 0.0,
    infancy_episodes: int = 10,
    eval_episodes: int = 100,
    mask_seed: int | None = None,
    bins=None,
    ranges=None,
    default_action: int | None = None,
) -> list[EvaluationResult]:
    """Evaluate many individuals at once, each as the per-individual path
    (:func:`~evorl_deap.evolution.evaluate.evaluate` with ``seed=seeds[i]`` and the same
    settings) evaluates it: the same seeds, budgets, semi-MDP updates and statistics.

    Tabular Q and EA-only results are identical to that path's (given an infancy env whose
    stream continues across episodes, see the module docstring); DQN and PPO agree to float
    rounding.

    :param newborns: trees (``gp.PrimitiveTree``) with a ``learned`` attribute (``None``: a
        fresh learner).
    :param seeds: one evaluation seed per newborn (``None``: as ``evaluate``'s default).
    :param pset: the primitive set of the trees.
    :param env_id: a gymnasium id; see :data:`BATCHED_ENV_IDS` for those run batched.
    :param learner: ``QLearner()``, ``DQNLearner()``, ``PPOLearner()`` or ``None`` (EA-only).
    :param rewardless: share of rewardless state bins during infancy.
    :param infancy_episodes: training episodes per individual.
    :param eval_episodes: greedy maturity episodes per individual.
    :param mask_seed: chooses the rewardless bins (default 0).
    :param bins: bins per dimension of the rewardless mask (and the Q-learner's cells).
    :param ranges: clipping ranges for unbounded dimensions.
    :param default_action: the EA-only action for silent ticks (default: the pset's).
    :returns: one :class:`~evorl_deap.evolution.evaluate.EvaluationResult` per newborn, in
        order. An exception raised for one individual carries its batch position as the
        attribute ``member``.
    """
    _check_settings(newborns, seeds, infancy_episodes, eval_episodes, rewardless)
    if not newborns:
        return []
    if default_action is None:
        default_action = pset.bt_spec.default_action
    mask_seed = 0 if mask_seed is None else mask_seed
    if env_id not in _PHYSICS:
        out = []
        for i, (ind, seed) in enumerate(zip(newborns, seeds)):
            try:
                out.append(_evaluate(ind, getattr(ind, "learned", None), pset, env_id, learner,
                                     rewardless, infancy_episodes, eval_episodes, seed,
                                     mask_seed, bins, ranges, default_action))
            except Exception as exc:
                raise _tag(exc, i) from None
        return out

    instincts = []
    for i, ind in enumerate(newborns):
        try:
            instincts.append(compile_bt(ind, pset))
        except Exception as exc:
            raise _tag(exc, i) from None
    n = len(newborns)
    coords = [[derive_seed(0 if s is None else s, k) for k in range(3)] for s in seeds]
    infancy_seeds = [c[0] for c in coords]
    learner_seeds = [c[1] for c in coords]
    maturity_seeds = [c[2] for c in coords]
    physics = _Physics(env_id)
    pinst = PopulationInstinct(instincts)
    learned = [getattr(ind, "learned", None) for ind in newborns]

    infancy = _InfancyStats(n)
    stacked = agents = None
    if isinstance(learner, (QLearner, DQNLearner, PPOLearner)):
        env = make_env(env_id, rewardless, mask_seed=mask_seed, bins=bins, ranges=ranges)
        try:
            stacked = _stack(learner, env, learned, learner_seeds, env_id)
            key_of = (_Cells(stacked.binning, env.binning) if isinstance(stacked, StackedQ)
                      else _observation)
            if infancy_episodes:
                _infancy(physics, pinst, stacked, key_of, env.binning, env.mask, infancy_seeds,
                         int(infancy_episodes), infancy)
        finally:
            env.close()
    elif learner is not None:
        agents = []
        for i in range(n):
            try:
                agents.append(_single_infancy(
                    instincts[i], learned[i], learner, env_id, rewardless, mask_seed, bins,
                    ranges, infancy_seeds[i], learner_seeds[i], int(infancy_episodes),
                    infancy, i,
                ))
            except Exception as exc:
                raise _tag(exc, i) from None

    returns, eval_steps, instinct_steps = _maturity(
        physics, pinst, stacked, agents, maturity_seeds, int(eval_episodes), default_action
    )
    threshold = _reward_threshold(env_id)
    out = []
    for i, ind in enumerate(newborns):
        fitness = float(returns[i].mean())
        steps_i = int(eval_steps[i])
        t_steps = int(infancy.steps[i])
        stats = {
            "fitness": fitness,
            "instinct_ratio": int(instinct_steps[i]) / steps_i if steps_i else 0.0,
            "train_episodes": int(infancy_episodes) if learner is not None else 1,
            "train_steps": t_steps,
            "train_instinct_ratio": (int(infancy.instinct_steps[i]) / t_steps
                                     if t_steps else 0.0),
            "infancy_return": (float(np.mean(infancy.returns[i])) if infancy.returns[i]
                               else float("nan")),
            "eval_episodes": int(eval_episodes),
            "eval_steps": steps_i,
            "solved": bool(threshold is not None and fitness >= threshold),
            "size": len(ind),
        }
        if stacked is not None:
            state = stacked.state(i)
        elif agents is not None:
            state = agents[i].get_state()
        else:
            state = None
        out.append(EvaluationResult((fitness,), state, stats))
    return out


def _stack(learner, env, learned, seeds, env_id: str):
    """The stacked learners of a batch; a state that does not fit names its member."""
    if any(state is not None for state in learned):
        probe = learner.build(env.observation_space, env.action_space, seed=0,
                              binning=env.binning, env_id=env_id)
        for i, state in enumerate(learned):
            if state is not None:
                try:
                    probe.set_state(state)
                except Exception as exc:
                    raise _tag(exc, i) from None
    if isinstance(learner, QLearner):
        return StackedQ.build(learner, env.observation_space, env.action_space, learned, seeds,
                              binning=env.binning, env_id=env_id)
    if isinstance(learner, PPOLearner):
        return StackedPPO.build(learner, env.observation_space, env.action_space, learned,
                                seeds)
    return StackedDQN.build(learner, env.observation_space, env.action_space, learned, seeds)


class _InfancyStats:
    """Per-individual infancy totals."""

    def __init__(self, n: int) -> None:
        self.returns: list[list[float]] = [[] for _ in range(n)]
        self.steps = np.zeros(n, dtype=np.int64)
        self.instinct_steps = np.zeros(n, dtype=np.int64)


def _single_infancy(instinct, learned, learner, env_id, rewardless, mask_seed, bins, ranges,
                    infancy_seed, learner_seed, episodes, stats: _InfancyStats, i: int):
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


class _CellIndex:
    """``binning.index_batch`` for the batches of one run, with the constants prepared once.

    The same float64 arithmetic per element (shift, scale, floor, clip, dot with the
    strides), so the cells are identical.
    """

    def __init__(self, binning) -> None:
        self.binning = binning
        self._fast = not binning.discrete and binning.n_bins < 2**53
        self._low = np.asarray(binning.low, dtype=np.float64)
        counts = np.asarray(binning.counts, dtype=np.float64)
        self._scale = counts / (np.asarray(binning.high, dtype=np.float64) - self._low)
        self._top = counts - 1.0
        strides = np.ones(len(counts))
        for d in range(len(counts) - 2, -1, -1):
            strides[d] = strides[d + 1] * counts[d + 1]
        self._strides = strides

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if not self._fast:
            return self.binning.index_batch(obs)
        cells = obs.astype(np.float64)
        cells -= self._low
        cells *= self._scale
        np.floor(cells, out=cells)
        np.fmax(cells, 0.0, out=cells)  # NaN -> cell 0, as Binning
        np.minimum(cells, self._top, out=cells)
        return (cells @ self._strides).astype(np.int64)


class _Cells:
    """A tabular learner's state key: its table cell (the env's cells when they are its own)."""

    def __init__(self, binning, env_binning) -> None:
        self.index = None if binning == env_binning else _CellIndex(binning)

    def __call__(self, obs: np.ndarray, env_cells: np.ndarray) -> np.ndarray:
        return env_cells if self.index is None else self.index(obs)


def _observation(obs: np.ndarray, env_cells: np.ndarray) -> np.ndarray:
    """A network learner's state key: the observation itself."""
    return obs


def _infancy(physics: _Physics, pinst: PopulationInstinct, stacked, key_of, env_binning,
             mask: np.ndarray, seeds: Sequence[int], episodes: int,
             stats: _InfancyStats) -> None:
    """All infancies at once (the runner's semi-MDP, row by row).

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
        returns, steps, inst = _rollout(physics, pinst, own, cols, obs, None)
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
    if isinstance(stacked, StackedQ) and physics.scalar_cartpole:
        for m in own.tolist():
            _cartpole_q_row(physics, pinst.instincts[m], stacked, m, env_binning, mask,
                            rngs[m], episodes, stats)
        return
    n = own.size
    cols, obs = physics.reset([rngs[m] for m in own.tolist()])
    ticker = pinst.ticker(own, obs.shape[1])
    env_index = _CellIndex(env_binning)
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
    max_steps = physics.max_steps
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


_F32 = struct.Struct("4f")


def _scalar_cells(binning) -> tuple[tuple[float, float, int, int], ...]:
    """``(low, scale, top, stride)`` per dimension: ``Binning.index``'s constants, as floats."""
    low = np.asarray(binning.low, dtype=np.float64)
    counts = np.asarray(binning.counts, dtype=np.int64)
    scale = counts.astype(np.float64) / (np.asarray(binning.high, dtype=np.float64) - low)
    strides = [1] * len(counts)
    for d in range(len(counts) - 2, -1, -1):
        strides[d] = strides[d + 1] * int(counts[d + 1])
    return tuple(zip(low.tolist(), scale.tolist(), (counts - 1).tolist(), strides))


def _cartpole_q_row(physics: _Physics, instinct, stacked: StackedQ, m: int, env_binning,
                    mask: np.ndarray, rng: np.random.Generator, episodes: int,
                    stats: _InfancyStats) -> None:
    """One tabular CartPole infancy as a plain Python loop over floats.

    The lockstep costs a fixed number of numpy calls per step whatever the number of rows,
    and an infancy's episodes follow each other, so a narrow batch pays that cost for every
    step of the longest infancy; one row in plain floats costs a few microseconds per step.
    The arithmetic is :func:`~evorl_deap.envs.cartpole.step_batch`'s (and the reference
    env's) operation for operation, observations are rounded to float32 as the env returns
    them, cells are ``Binning.index``'s, the instinct runs its scalar face, and the member's
    table, counts, age, epsilon and random numbers are those of ``stacked``.
    """
    fn = instinct._fn  # the scalar tick's generated function (bt.compile), floats in
    n_actions = stacked.n_actions
    q = stacked.q[m].reshape(-1).tolist()
    visits = stacked.visits[m].reshape(-1).tolist()
    uniform = stacked.stream(m)
    eps = float(stacked.epsilon[m])
    gamma, lr, skip = stacked.gamma, stacked._lr, stacked._skip
    env_dims = _scalar_cells(env_binning)
    q_dims = env_dims if stacked.binning == env_binning else _scalar_cells(stacked.binning)
    rewardless = mask.tolist()
    low, high, max_steps = physics.low, physics.high, physics.max_steps
    pml, total_mass, gravity, length, masspole, tau = (
        cartpole.POLEMASS_LENGTH, cartpole.TOTAL_MASS, cartpole.GRAVITY, cartpole.LENGTH,
        cartpole.MASSPOLE, cartpole.TAU)
    x_thr, th_thr, force_mag = cartpole.X_THRESHOLD, cartpole.THETA_THRESHOLD, cartpole.FORCE_MAG
    cos, sin = math.cos, math.sin
    pack, unpack = _F32.pack, _F32.unpack
    same = q_dims is env_dims
    steps = inst_steps = 0
    for _ in range(episodes):
        x, x_dot, theta, theta_dot = rng.uniform(low=low, high=high, size=(4,)).tolist()
        obs = unpack(pack(x, x_dot, theta, theta_dot))
        base = 0
        for v, (lo, sc, top, st) in zip(obs, q_dims):
            i = int((v - lo) * sc) if v > lo else 0
            base += (top if i > top else i) * st
        base *= n_actions
        pending = feedback = False
        p_slot = 0
        acc = disc = 0.0
        t = 0
        while True:
            decision = fn(*obs)
            if decision < 0:
                row = q[base:base + n_actions]
                if pending and (feedback or not skip):
                    target = acc + disc * max(row)
                    q[p_slot] += lr * (target - q[p_slot])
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
            force = force_mag if action == 1 else -force_mag
            costheta = cos(theta)
            sintheta = sin(theta)
            temp = (force + pml * (theta_dot * theta_dot) * sintheta) / total_mass
            thetaacc = (gravity * sintheta - costheta * temp) / (
                length * (4.0 / 3.0 - masspole * (costheta * costheta) / total_mass))
            xacc = temp - pml * thetaacc * costheta / total_mass
            x, x_dot = x + tau * x_dot, x_dot + tau * xacc
            theta, theta_dot = theta + tau * theta_dot, theta_dot + tau * thetaacc
            t += 1
            terminated = x < -x_thr or x > x_thr or theta < -th_thr or theta > th_thr
            obs = unpack(pack(x, x_dot, theta, theta_dot))
            ecell = 0
            for v, (lo, sc, top, st) in zip(obs, env_dims):
                i = int((v - lo) * sc) if v > lo else 0
                ecell += (top if i > top else i) * st
            if pending:
                if rewardless[ecell]:
                    feedback = False
                else:
                    acc += disc * 1.0
                disc *= gamma
            if same:
                base = ecell * n_actions
            else:
                base = 0
                for v, (lo, sc, top, st) in zip(obs, q_dims):
                    i = int((v - lo) * sc) if v > lo else 0
                    base += (top if i > top else i) * st
                base *= n_actions
            if terminated or t >= max_steps:
                break
        if pending and (feedback or not skip):
            target = acc if terminated else acc + disc * max(q[base:base + n_actions])
            q[p_slot] += lr * (target - q[p_slot])
            visits[p_slot] += 1.0
        stacked.end_episode(np.array([m]))
        eps = float(stacked.epsilon[m])
        stats.returns[m].append(float(t))  # CartPole's reward is 1 per step
        steps += t
    shape = stacked.q[m].shape
    stacked.q[m] = np.array(q).reshape(shape)
    stacked.visits[m] = np.array(visits).reshape(shape)
    stats.steps[m] = steps
    stats.instinct_steps[m] = inst_steps


def _rollout(physics: _Physics, pinst: PopulationInstinct, own: np.ndarray, cols: np.ndarray,
             obs: np.ndarray, greedy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
        if t >= physics.max_steps:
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


def _maturity(physics: _Physics, pinst: PopulationInstinct, stacked: StackedQ | None, agents,
              seeds: Sequence[int], episodes: int, default_action: int):
    """Greedy episodes of every individual side by side (``len(seeds) x episodes`` rows).

    :returns: ``(returns, steps, instinct_steps)``: ``(n, episodes)`` true returns and the
        per-individual counts of live steps and instinct-decided live steps.
    """
    n = len(seeds)
    own = np.repeat(np.arange(n), episodes)
    parts = [physics.maturity_reset(s, episodes) for s in seeds]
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
    returns, steps, inst = _rollout(physics, pinst, own, cols, obs, greedy)
    return (returns.reshape(n, episodes), steps.reshape(n, episodes).sum(axis=1),
            inst.reshape(n, episodes).sum(axis=1))


class _TableGreedy:
    """Greedy actions of frozen Q-tables: one argmax per cell, computed once."""

    def __init__(self, stacked: StackedQ) -> None:
        self.index = _CellIndex(stacked.binning)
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


def evaluate_chunk(evaluate_population_fn, job) -> list[EvaluationResult]:
    """Run one batch of the loop's population and return its results.

    ``job`` is ``(generation, start, newborns, seeds)``: the batch holds the individuals
    ``start, start + 1, ...`` of the generation. Any exception is re-raised as an
    :class:`~evorl_deap.evolution.evaluate.EvaluationError` naming the generation and, where
    the failure belongs to one individual, its index and tree.
    """
    generation, start, newborns, seeds = job
    try:
        results = list(evaluate_population_fn(newborns, seeds))
        if len(results) != len(newborns):
            raise ValueError(f"evaluate_population returned {len(results)} results for "
                             f"{len(newborns)} newborns")
        return results
    except Exception as exc:
        member = getattr(exc, "member", None)
        if member is not None and 0 <= member < len(newborns):
            who = f"individual {start + member} ({newborns[member]})"
        else:
            who = f"individuals {start}..{start + len(newborns) - 1} (a batch)"
        raise EvaluationError(
            f"evaluation failed at generation {generation}, {who}: "
            f"{type(exc).__name__}: {exc}"
        ) from exc
