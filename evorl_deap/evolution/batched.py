"""Population-batched evaluation: every individual's infancy in lockstep, then one maturity.

:func:`evaluate_population` gives the results of :func:`~evorl_deap.evolution.evaluate.evaluate`
for many individuals at once, and :func:`evaluate_chunk` runs one batch of the loop's
population, naming the individual that failed. Env ids without row physics
(:data:`~evorl_deap.envs.BATCHED_ENV_IDS`) fall back to the per-individual path.

The one idea: every row draws its randomness from its own individual's seed, through the same
generators the per-individual path uses (the infancy env's resets, the learner's epsilon
draws, the maturity env's initial states), and the batched physics equal gymnasium's bit for
bit. So a result depends only on the individual and its seed, never on the split of the
population into batches, and for tabular Q it is *identical* to the per-individual path: the
library's ``train`` on ``make_env`` followed by ``maturity``, with the infancy env seeded once
and its stream continuing from episode to episode. DQN and PPO agree with it to float rounding.

The pieces: :mod:`~evorl_deap.bt.population` (the instincts ticked on their own
rows), :func:`~evorl_deap.envs.row_physics` (the env's
:class:`~evorl_deap.envs.rows.RowPhysics`, each row reset from its own generator) and
:mod:`~evorl_deap.evolution.batched_rollouts` (the lockstep infancy and maturity loops).
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from typing import Any

import numpy as np

from evorl_deap.bt import PopulationInstinct, compile_bt
from evorl_deap.envs import BATCHED_ENV_IDS, env_spec, make_env, row_physics
from evorl_deap.evolution.batched_rollouts import (
    InfancyStats,
    infancy_loop,
    maturity_loop,
    single_infancy,
)
from evorl_deap.evolution.evaluate import (
    EvaluationError,
    EvaluationResult,
    _evaluate,
    _reward_threshold,
)
from evorl_deap.evolution.seeding import derive_seed
from evorl_deap.learners import DQNLearner, PPOLearner, QLearner
from evorl_deap.learners.batched_nets import StackedDQN
from evorl_deap.learners.batched_ppo import StackedPPO
from evorl_deap.learners.batched_q import StackedQ

__all__ = ["BATCHED_ENV_IDS", "PopulationInstinct", "evaluate_chunk", "evaluate_population"]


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
    env_kwargs: dict | None = None,
) -> list[EvaluationResult]:
    """Evaluate many individuals at once, each as the per-individual path
    (:func:`~evorl_deap.evolution.evaluate.evaluate` with ``seed=seeds[i]`` and the same
    settings) evaluates it: the same seeds, budgets, semi-MDP updates and statistics.

    Tabular Q and EA-only results are identical to that path's (given an infancy env whose
    stream continues across episodes, see the module docstring); DQN and PPO agree to float
    rounding.

    :param newborns: trees (``gp.PrimitiveTree``) with a ``learned`` attribute (``None``: a
        fresh learner).
    :param seeds: one evaluation seed per newborn (``None``: drawn from Python's ``random``,
        as ``evaluate``'s default).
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
    :param env_kwargs: keyword arguments for ``gym.make``; given any, every individual runs
        the per-individual path (the batched dynamics know only the registered settings).
    :returns: one :class:`~evorl_deap.evolution.evaluate.EvaluationResult` per newborn, in
        order. An exception raised for one individual carries its batch position as the
        attribute ``member``.
    """
    _check_settings(newborns, seeds, infancy_episodes, eval_episodes, rewardless)
    if not newborns:
        return []
    seeds = [random.getrandbits(63) if s is None else s for s in seeds]
    if default_action is None:
        default_action = pset.bt_spec.default_action
    mask_seed = 0 if mask_seed is None else mask_seed
    settings = (learner, rewardless, infancy_episodes, eval_episodes, mask_seed, bins, ranges,
                default_action)
    if env_id not in BATCHED_ENV_IDS or env_kwargs:
        return _per_individual(newborns, seeds, pset, env_id, settings, env_kwargs)
    return _batched(newborns, seeds, pset, env_id, settings)


def _per_individual(newborns, seeds, pset, env_id, settings, env_kwargs):
    """:func:`evaluate_population` one individual at a time (ids without row physics)."""
    learner, rewardless, infancy_episodes, eval_episodes, mask_seed, bins, ranges, \
        default_action = settings
    out = []
    for i, (ind, seed) in enumerate(zip(newborns, seeds)):
        try:
            out.append(_evaluate(ind, getattr(ind, "learned", None), pset, env_id, learner,
                                 rewardless, infancy_episodes, eval_episodes, seed,
                                 mask_seed, bins, ranges, default_action,
                                 env_kwargs=env_kwargs))
        except Exception as exc:
            raise _tag(exc, i) from None
    return out


def _batched(newborns, seeds, pset, env_id, settings):
    """:func:`evaluate_population` on the env's row physics: infancies, then one maturity."""
    learner, rewardless, infancy_episodes, eval_episodes, mask_seed, bins, ranges, \
        default_action = settings
    infancy_episodes, eval_episodes = int(infancy_episodes), int(eval_episodes)
    instincts = []
    for i, ind in enumerate(newborns):
        try:
            instincts.append(compile_bt(ind, pset))
        except Exception as exc:
            raise _tag(exc, i) from None
    coords = [[derive_seed(s, k) for k in range(3)] for s in seeds]
    infancy_seeds, learner_seeds, maturity_seeds = ([c[k] for c in coords] for k in range(3))
    physics = row_physics(env_id)
    max_steps = int(env_spec(env_id).max_episode_steps)
    pinst = PopulationInstinct(instincts)
    learned = [getattr(ind, "learned", None) for ind in newborns]

    infancy = InfancyStats(len(newborns))
    stacked = agents = None
    if isinstance(learner, (QLearner, DQNLearner, PPOLearner)):
        env = make_env(env_id, rewardless, mask_seed=mask_seed, bins=bins, ranges=ranges)
        try:
            stacked = _stack(learner, env, learned, learner_seeds, env_id)
            if infancy_episodes:
                infancy_loop(physics, max_steps, pinst, stacked, _state_key(stacked, env),
                             env.binning, env.mask, infancy_seeds, infancy_episodes, infancy)
        finally:
            env.close()
    elif learner is not None:
        agents = []
        for i in range(len(newborns)):
            try:
                agents.append(single_infancy(
                    instincts[i], learned[i], learner, env_id, rewardless, mask_seed, bins,
                    ranges, infancy_seeds[i], learner_seeds[i], infancy_episodes, infancy, i,
                ))
            except Exception as exc:
                raise _tag(exc, i) from None

    returns, eval_steps, instinct_steps = maturity_loop(
        physics, max_steps, pinst, stacked, agents, maturity_seeds, eval_episodes,
        default_action,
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
            "train_episodes": infancy_episodes if learner is not None else 1,
            "train_steps": t_steps,
            "train_instinct_ratio": (int(infancy.instinct_steps[i]) / t_steps
                                     if t_steps else 0.0),
            "infancy_return": (float(np.mean(infancy.returns[i])) if infancy.returns[i]
                               else float("nan")),
            "eval_episodes": eval_episodes,
            "eval_steps": steps_i,
            "solved": bool(threshold is not None and fitness >= threshold),
            "size": len(ind),
        }
        out.append(EvaluationResult((fitness,), _learner_facts(stacked, agents, i, stats),
                                    stats))
    return out


def _learner_facts(stacked, agents, i: int, stats: dict):
    """Member ``i``'s learned state; its gradient-step counts go into ``stats``."""
    if hasattr(stacked, "grad_steps"):
        stats["grad_steps"] = int(stacked.grad_steps[i])
        stats["learner_transitions"] = int(stacked.steps[i])
    elif agents is not None and hasattr(agents[i], "grad_steps"):
        stats["grad_steps"] = int(agents[i].grad_steps)
        stats["learner_transitions"] = int(agents[i].transitions)
    if stacked is not None:
        return stacked.state(i)
    if agents is not None:
        return agents[i].get_state()
    return None


def _state_key(stacked, env):
    """``key_of(obs, env_cells)``: what the stacked learner's ``act`` and ``observe`` take.

    A table's cell (the env's cells when the table uses the env's binning), else the
    observation itself.
    """
    if not isinstance(stacked, StackedQ):
        return lambda obs, env_cells: obs
    if stacked.binning == env.binning:
        return lambda obs, env_cells: env_cells
    index = stacked.binning.index_batch
    return lambda obs, env_cells: index(obs)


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
