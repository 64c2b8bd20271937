"""An individual's life, written once: its infancy (learning where the instinct is silent),
then its maturity (greedy episodes on the true reward that make its fitness).

:func:`lives` lives a batch of newborns through the lockstep loops of
:mod:`~evorl_deap.evolution.lockstep`, on one :class:`~evorl_deap.evolution.lockstep.World`
per call: the env's :class:`~evorl_deap.envs.RowPhysics` for the ids with numpy dynamics
(:data:`~evorl_deap.envs.BATCHED_ENV_IDS`, registered settings), else a
:class:`~evorl_deap.envs.GymRows` of gymnasium instances (FrozenLake, LunarLander,
``module:Id`` envs, any ``gym.make`` keyword). ``evaluate`` is a population of one,
``evaluate_population`` a population of many; :class:`LifeSettings` holds what they share.

The one idea: every row draws its randomness from its own individual's seed, split three ways
(infancy env, learner, maturity env), through the generators a single gymnasium env would use:
the infancy env seeded once and its stream continuing from episode to episode, the maturity
as ``make_vec_env(env_id, eval_episodes, seed=...)`` seeds it. So a result depends only on the
individual and its seed, never on the population it was evaluated with.

Learners: ``QLearner``, ``DQNLearner`` and ``PPOLearner`` run stacked
(:class:`~evorl_deap.learners.StackedQ`, ``StackedDQN``, ``StackedPPO``); any other config
(a user's own) runs as its live learners behind :class:`LiveLearners`.
"""

from __future__ import annotations

import copy
import random
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from evorl_deap.bt import PopulationInstinct, compile_bt
from evorl_deap.envs import RowPhysics, env_rows, env_spec, make_env
from evorl_deap.envs.rewardless import check_fraction
from evorl_deap.evolution.greedy import DefaultAction, StackedGreedy, TableGreedy
from evorl_deap.evolution.lockstep import InfancyStats, World, infancy_loop, maturity_loop
from evorl_deap.evolution.seeding import derive_seed
from evorl_deap.learners import (
    DQNLearner,
    PPOLearner,
    QLearner,
    StackedQ,
)

__all__ = ["EvaluationResult", "LifeSettings", "LiveLearners", "greedy_of", "lives", "maturity",
           "stack_learners"]


@dataclass(frozen=True)
class EvaluationResult:
    """What one evaluation sends back across a process boundary."""

    fitness: tuple[float, ...]
    learned: dict[str, np.ndarray] | None
    stats: dict[str, Any]


def _count(name: str, value, minimum: int) -> int:
    ok = not isinstance(value, bool) and isinstance(value, (int, float, np.integer,
                                                            np.floating))
    if not ok or value != int(value) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}; got {value!r}")
    return int(value)


@dataclass(frozen=True)
class LifeSettings:
    """How every individual of a run lives: checked once, shared by all evaluations."""

    #: A learner config (``QLearner()``, ``DQNLearner()``, ``PPOLearner()``, a user's own),
    #: or ``None`` for EA-only (no infancy; silent ticks take ``default_action``).
    learner: Any = None
    #: Share of the state bins that give no reward feedback during infancy, in [0, 1].
    rewardless: float = 0.0
    #: Training episodes per individual (the paper: 10). EA-only spends none; its one counted
    #: "training episode" per evaluation is reported in the statistics.
    infancy_episodes: int = 10
    #: Greedy maturity episodes that make the fitness (the paper: 100).
    eval_episodes: int = 100
    #: Chooses the rewardless bins, the same for every individual of a run (``None``: 0, one
    #: fixed problem).
    mask_seed: Any = 0
    #: Bins per dimension of the rewardless mask (and the Q-learner's cells).
    bins: Any = None
    #: Clipping ranges for unbounded dimensions.
    ranges: Any = None
    #: The EA-only action for silent ticks (``None``: the pset's).
    default_action: int | None = None
    #: Keyword arguments for ``gym.make`` of the infancy and maturity envs, e.g.
    #: ``{"is_slippery": False}`` (``None`` or empty: the registered settings; given any, the
    #: rows are gymnasium instances, the numpy dynamics know only the registered settings).
    env_kwargs: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "infancy_episodes", _count("infancy_episodes", self.infancy_episodes, 0))
        set_(self, "eval_episodes", _count("eval_episodes", self.eval_episodes, 1))
        check_fraction(self.rewardless, "rewardless")
        if self.mask_seed is None:
            set_(self, "mask_seed", 0)
        a = self.default_action
        if a is not None and (isinstance(a, bool) or not isinstance(a, (int, np.integer))):
            raise TypeError(f"default_action must be an int or None; got {a!r}")
        if self.env_kwargs is not None and not isinstance(self.env_kwargs, Mapping):
            raise TypeError(f"env_kwargs must be a dict or None; got {self.env_kwargs!r}")
        set_(self, "env_kwargs", dict(self.env_kwargs) if self.env_kwargs else None)


class LiveLearners:
    """The stacked face (``act``, ``observe``, ``end_episode``, ``finish``, ``state``) over a
    list of live learners, one per member: how a learner without a stacked form (any config
    whose ``build`` returns a :class:`~evorl_deap.learners.Learner`) runs through the loops.
    Each learner sees what :func:`~evorl_deap.learners.run_episode` would give it: one
    observation as the env returns it (an ``int`` for a ``Discrete`` space), Python numbers.

    :param learners: the live learners, member ``i`` at index ``i``.
    :param discrete: the observation space is ``Discrete`` (rows hold ``(n, 1)`` states).
    """

    def __init__(self, learners: Sequence[Any], discrete: bool) -> None:
        self.learners = list(learners)
        self.discrete = discrete

    @property
    def gamma(self) -> float:
        """The discount of the learners' config (``run_episode`` reads the same field)."""
        return float(self.learners[0].config.gamma)

    def _obs(self, row: np.ndarray):
        return int(row[0]) if self.discrete else row.copy()

    def act(self, members: np.ndarray, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        """One action per row, from the row's member."""
        return np.array([self.learners[m].act(self._obs(o), explore)
                         for m, o in zip(members.tolist(), obs)], dtype=np.int64)

    def act_batch(self, members: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """Greedy actions, each member's ``act_batch`` on its own rows (``members`` sorted)."""
        out = np.empty(members.size, dtype=np.int64)
        bounds = np.flatnonzero(np.diff(members)) + 1
        for s, e in zip([0, *bounds.tolist()], [*bounds.tolist(), members.size]):
            rows = obs[s:e].reshape(-1) if self.discrete else obs[s:e]
            out[s:e] = self.learners[int(members[s])].act_batch(rows)
        return out

    def observe(self, members, obs, actions, rewards, next_obs, discounts, terminated,
                feedback) -> None:
        """One semi-MDP transition per row, as ``run_episode`` passes it."""
        for j, m in enumerate(members.tolist()):
            self.learners[m].observe(self._obs(obs[j]), int(actions[j]), float(rewards[j]),
                                     self._obs(next_obs[j]), float(discounts[j]),
                                     bool(terminated[j]), bool(feedback[j]))

    def end_episode(self, members: np.ndarray) -> None:
        """Each member's ``end_episode``."""
        for m in np.asarray(members).tolist():
            self.learners[m].end_episode()

    def finish(self, members: np.ndarray) -> None:
        """Each member's ``finish``."""
        for m in np.asarray(members).tolist():
            self.learners[m].finish()

    def state(self, member: int) -> dict[str, np.ndarray]:
        """Member ``member``'s ``get_state()``."""
        return self.learners[member].get_state()


def _tag(exc: BaseException, member: int) -> BaseException:
    """Mark ``exc`` as raised by batch member ``member`` (read by ``evaluate_chunk``)."""
    exc.member = member  # type: ignore[attr-defined]
    return exc


def _world(env_id: str, s: LifeSettings, infancy: bool):
    """``(world, observation_space, action_space)`` of ``env_id``; the world's binning and
    mask are the infancy env's (given only for an ``infancy``)."""
    rows, max_steps, check = env_rows(env_id, s.env_kwargs, rewardless=s.rewardless,
                                      mask_seed=s.mask_seed, bins=s.bins, ranges=s.ranges)
    if not isinstance(rows, RowPhysics):
        return (World(rows, max_steps, rows.binning, rows.mask, check),
                rows.observation_space, rows.action_space)
    if not infancy:
        return World(rows, max_steps), None, None
    env = make_env(env_id, s.rewardless, mask_seed=s.mask_seed, bins=s.bins, ranges=s.ranges)
    try:
        world = World(rows, max_steps, env.binning, env.mask)
        return world, env.observation_space, env.action_space
    finally:
        env.close()


def lives(newborns: Sequence[Any], seeds: Sequence[int | None], *, pset, env_id: str,
          settings: LifeSettings) -> list[EvaluationResult]:
    """Live every newborn: infancies in lockstep, then one maturity of all of them.

    :param newborns: trees with a ``learned`` attribute (``None``: a fresh learner).
    :param seeds: one evaluation seed per newborn (``None``: drawn from Python's ``random``).
    :param pset: the primitive set of the trees.
    :param env_id: a gymnasium id.
    :param settings: the run's :class:`LifeSettings`.
    :returns: one :class:`EvaluationResult` per newborn, in order. An exception raised for
        one individual carries its batch position as the attribute ``member``.
    """
    if len(seeds) != len(newborns):
        raise ValueError(f"seeds must have one entry per newborn ({len(newborns)}); got "
                         f"{len(seeds)}")
    if not newborns:
        return []
    s = settings
    seeds = [random.getrandbits(63) if x is None else x for x in seeds]
    default_action = pset.bt_spec.default_action if s.default_action is None \
        else s.default_action
    instincts = []
    for i, ind in enumerate(newborns):
        try:
            instincts.append(compile_bt(ind, pset))
        except Exception as exc:
            raise _tag(exc, i) from None
    infancy_seeds, learner_seeds, maturity_seeds = ([derive_seed(x, k) for x in seeds]
                                                    for k in range(3))
    pinst = PopulationInstinct(instincts)
    learned = [getattr(ind, "learned", None) for ind in newborns]
    world, obs_space, act_space = _world(env_id, s, s.learner is not None)
    try:
        infancy = InfancyStats(len(newborns))
        stacked = None
        if s.learner is not None:
            stacked = stack_learners(s.learner, obs_space, act_space, world.binning, learned,
                                     learner_seeds, infancy_seeds, env_id)
            infancy_loop(world, pinst, stacked, _state_key(stacked, world.binning),
                         [np.random.default_rng(x) for x in infancy_seeds],
                         s.infancy_episodes, infancy)
        returns, eval_steps, instinct_steps = maturity_loop(
            world, pinst, greedy_of(stacked, default_action), maturity_seeds,
            s.eval_episodes)
    finally:
        close = getattr(world.rows, "close", None)
        if close is not None:
            close()
    threshold = env_spec(env_id).reward_threshold
    out = []
    for i, ind in enumerate(newborns):
        fitness = float(returns[i].mean())
        steps_i, t_steps = int(eval_steps[i]), int(infancy.steps[i])
        stats = {
            "fitness": fitness,
            "instinct_ratio": int(instinct_steps[i]) / steps_i if steps_i else 0.0,
            "train_episodes": s.infancy_episodes if s.learner is not None else 1,
            "train_steps": t_steps,
            "train_instinct_ratio": (int(infancy.instinct_steps[i]) / t_steps
                                     if t_steps else 0.0),
            "infancy_return": (float(np.mean(infancy.returns[i])) if infancy.returns[i]
                               else float("nan")),
            "eval_episodes": s.eval_episodes,
            "eval_steps": steps_i,
            "solved": bool(threshold is not None and fitness >= float(threshold)),
            "size": len(ind),
        }
        out.append(EvaluationResult((fitness,), _learner_facts(stacked, i, stats), stats))
    return out


def greedy_of(stacked, default_action: int, members: np.ndarray | None = None):
    """``greedy(members, obs)`` of the mature learners: frozen tables, stacked networks, live
    learners, or (``stacked`` is ``None``: EA-only) the default action.

    :param members: only these members are asked, row group ``i`` being ``members[i]`` (a
        table's argmax is then taken for them alone); ``None``: every member, by its index.
    """
    if isinstance(stacked, StackedQ):
        return TableGreedy(stacked, members)
    if isinstance(stacked, LiveLearners):
        policy = stacked.act_batch
    elif stacked is not None:
        policy = StackedGreedy(stacked)
    else:
        policy = DefaultAction(default_action)
    return policy if members is None else (lambda rows, obs: policy(members[rows], obs))


def _learner_facts(stacked, i: int, stats: dict):
    """Member ``i``'s learned state; its gradient-step counts go into ``stats``."""
    if stacked is None:
        return None
    if isinstance(stacked, LiveLearners):
        live = stacked.learners[i]
        if hasattr(live, "grad_steps"):
            stats["grad_steps"] = int(live.grad_steps)
            stats["learner_transitions"] = int(live.transitions)
    elif hasattr(stacked, "grad_steps"):
        stats["grad_steps"] = int(stacked.grad_steps[i])
        stats["learner_transitions"] = int(stacked.steps[i])
    return stacked.state(i)


def _state_key(stacked, env_binning):
    """``key_of(obs, env_cells)``: what the stacked learner's ``act`` and ``observe`` take.

    A table's cell (the env's cells when the table uses the env's binning), else the
    observation itself.
    """
    if not isinstance(stacked, StackedQ):
        return lambda obs, env_cells: obs
    if stacked.binning == env_binning:
        return lambda obs, env_cells: env_cells
    index = stacked.binning.index_batch
    return lambda obs, env_cells: index(obs)


def stack_learners(learner, obs_space, act_space, binning, learned, seeds, space_seeds,
                   env_id: str):
    """The learners of a batch, stacked (a user's own config: :class:`LiveLearners`, each
    learner's action space seeded with ``space_seeds[i]`` as ``make_env(seed=...)`` seeds it);
    a state that does not fit names its member."""
    if not isinstance(learner, (QLearner, DQNLearner, PPOLearner)):
        live = []
        for i, (state, seed, space_seed) in enumerate(zip(learned, seeds, space_seeds)):
            space = copy.deepcopy(act_space)
            space.seed(space_seed)  # as make_env(seed=...) seeds its action space
            try:
                agent = learner.build(obs_space, space, seed=seed, binning=binning,
                                      env_id=env_id)
                if state is not None:
                    agent.set_state(state)
            except Exception as exc:
                raise _tag(exc, i) from None
            live.append(agent)
        return LiveLearners(live, isinstance(obs_space, spaces.Discrete))
    fresh = [None] * len(learned)
    if isinstance(learner, QLearner):
        stack = StackedQ.build(learner, obs_space, act_space, fresh, seeds, binning=binning,
                               env_id=env_id)
    else:
        stack = learner.stack_type().build(learner, obs_space, act_space, fresh, seeds)
    for i, state in enumerate(learned):
        if state is not None:
            try:
                stack.load(i, state)
            except Exception as exc:
                raise _tag(exc, i) from None
    return stack


def maturity(instinct, learner, env_id: str, episodes: int, seed: int | None,
             default_action: int = 0, **env_kwargs) -> tuple[np.ndarray, int, int]:
    """Greedy rollouts of one instinct and live learner: ``episodes`` episodes side by side,
    on the true reward, seeded as ``make_vec_env(env_id, episodes, seed=seed)``.

    The instinct decides where it claims the state; the (greedy) learner, or
    ``default_action`` when there is none, decides elsewhere.

    :param instinct: a compiled tree (:func:`~evorl_deap.compile_bt`), or any object whose
        ``batch(obs)`` returns ``(actions, claimed)`` as the compiled tree's does.
    :param learner: a live learner (its ``act_batch`` is used), or ``None``.
    :param env_kwargs: ``bins`` and ``ranges`` of the env's binning, and keyword arguments
        for ``gym.make``.
    :returns: ``(returns, steps, instinct_steps)``: the per-episode true returns, the env steps
        taken by live episodes, and how many of those the instinct decided.
    """
    bins, ranges = env_kwargs.pop("bins", None), env_kwargs.pop("ranges", None)
    s = LifeSettings(eval_episodes=episodes, bins=bins, ranges=ranges,
                     env_kwargs=env_kwargs or None)
    world, obs_space, _ = _world(env_id, s, False)
    if obs_space is None:
        obs_space = getattr(world.rows, "observation_space", None)
    try:
        greedy = (DefaultAction(default_action) if learner is None else
                  LiveLearners([learner], isinstance(obs_space, spaces.Discrete)).act_batch)
        returns, steps, inst = maturity_loop(
            world, PopulationInstinct([instinct if hasattr(instinct, "decision_table")
                                       else _Untabled(instinct)]), greedy,
            [random.getrandbits(63) if seed is None else seed], s.eval_episodes)
    finally:
        close = getattr(world.rows, "close", None)
        if close is not None:
            close()
    return returns[0], int(steps[0]), int(inst[0])


class _Untabled:
    """An instinct known only by its ``batch`` face (no decision table): ticked by it."""

    def __init__(self, instinct) -> None:
        self.batch = instinct.batch

    def decision_table(self) -> None:
        return None
