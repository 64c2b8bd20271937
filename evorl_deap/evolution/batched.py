"""Population-batched evaluation: every individual's infancy in lockstep, then one maturity.

:func:`evaluate_population` gives the results of :func:`~evorl_deap.evolution.evaluate.evaluate`
for many individuals at once, and :func:`evaluate_chunk` runs one batch of the loop's
population, naming the individual that failed. Both faces live through one loop,
:func:`~evorl_deap.evolution.life.lives`: a result depends only on the individual and its seed,
never on the split of the population into batches, and equals ``evaluate``'s.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from evorl_deap.bt import PopulationInstinct
from evorl_deap.envs import BATCHED_ENV_IDS
from evorl_deap.evolution.evaluate import EvaluationError
from evorl_deap.evolution.life import EvaluationResult, LifeSettings, lives

__all__ = ["BATCHED_ENV_IDS", "PopulationInstinct", "evaluate_chunk", "evaluate_population"]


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
    """Evaluate many individuals at once, each as
    :func:`~evorl_deap.evolution.evaluate.evaluate` (with ``seed=seeds[i]`` and the same
    settings) evaluates it: the same seeds, budgets, semi-MDP updates and statistics.

    Results are identical to ``evaluate``'s (one loop, :mod:`~evorl_deap.evolution.life`).

    :param newborns: trees (``gp.PrimitiveTree``) with a ``learned`` attribute (``None``: a
        fresh learner).
    :param seeds: one evaluation seed per newborn (``None``: drawn from Python's ``random``,
        as ``evaluate``'s default).
    :param pset: the primitive set of the trees.
    :param env_id: a gymnasium id; :data:`BATCHED_ENV_IDS` run on numpy row physics, any
        other on rows of gymnasium instances (:class:`~evorl_deap.envs.GymRows`).
    :param learner: ``QLearner()``, ``DQNLearner()``, ``PPOLearner()`` or ``None`` (EA-only).
    :param rewardless: share of rewardless state bins during infancy.
    :param infancy_episodes: training episodes per individual.
    :param eval_episodes: greedy maturity episodes per individual.
    :param mask_seed: chooses the rewardless bins (default 0).
    :param bins: bins per dimension of the rewardless mask (and the Q-learner's cells).
    :param ranges: clipping ranges for unbounded dimensions.
    :param default_action: the EA-only action for silent ticks (default: the pset's).
    :param env_kwargs: keyword arguments for ``gym.make``; given any, the rows are gymnasium
        instances (the numpy dynamics know only the registered settings).
    :returns: one :class:`~evorl_deap.evolution.evaluate.EvaluationResult` per newborn, in
        order. An exception raised for one individual carries its batch position as the
        attribute ``member``.
    """
    settings = LifeSettings(learner, rewardless, infancy_episodes, eval_episodes, mask_seed,
                            bins, ranges, default_action, env_kwargs)
    if len(seeds) != len(newborns):
        raise ValueError(f"seeds must have one entry per newborn ({len(newborns)}); got "
                         f"{len(seeds)}")
    return lives(newborns, seeds, pset=pset, env_id=env_id, settings=settings)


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
