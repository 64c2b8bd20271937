"""Population-batched evaluation: every individual's infancy in lockstep, then one maturity.

:func:`evaluate_population` gives the results of :func:`~evorl_deap.evolution.evaluate.evaluate`
for many individuals at once, through the one loop :func:`~evorl_deap.evolution.life.lives`: a
result depends only on the individual and its seed, never on the split of the population into
batches. :func:`evaluate_chunk` runs one batch of the loop's population (through a batched
evaluation, or :func:`evaluate_each` of a per-individual one), naming the individual that
failed.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from evorl_deap.evolution.evaluate import EvaluationError
from evorl_deap.evolution.life import EvaluationResult, LifeSettings, lives

__all__ = ["evaluate_chunk", "evaluate_each", "evaluate_population"]


def evaluate_population(newborns: Sequence[Any], seeds: Sequence[int | None], *, pset,
                        env_id: str, **settings) -> list[EvaluationResult]:
    """Evaluate many individuals at once, each as
    :func:`~evorl_deap.evolution.evaluate.evaluate` with ``seed=seeds[i]`` and the same
    settings evaluates it: one loop (:func:`~evorl_deap.evolution.life.lives`), the same
    numbers.

    :param newborns: trees (``gp.PrimitiveTree``) with a ``learned`` attribute (``None``: a
        fresh learner).
    :param seeds: one evaluation seed per newborn (``None``: drawn from Python's ``random``,
        as ``evaluate``'s default).
    :param pset: the primitive set of the trees.
    :param env_id: a gymnasium id; :data:`~evorl_deap.envs.BATCHED_ENV_IDS` run on numpy row
        physics, any other on rows of gymnasium instances (:class:`~evorl_deap.envs.GymRows`).
    :param settings: the fields of :class:`~evorl_deap.evolution.life.LifeSettings`
        (``learner``, ``rewardless``, ``infancy_episodes``, ...), as keywords.
    :returns: one :class:`~evorl_deap.evolution.life.EvaluationResult` per newborn, in order.
        An exception raised for one individual carries its batch position as the attribute
        ``member``.
    """
    return lives(newborns, seeds, pset=pset, env_id=env_id, settings=LifeSettings(**settings))


def evaluate_each(evaluate_fn, newborns: Sequence[Any],
                  seeds: Sequence[int]) -> list[EvaluationResult]:
    """A batched evaluation made of a per-individual one: ``evaluate_fn(newborn, seed=seed)``
    for each, with what it left in ``learned`` and ``stats``; an exception carries the failing
    newborn's batch position as the attribute ``member``."""
    results = []
    for i, (newborn, seed) in enumerate(zip(newborns, seeds)):
        try:
            fitness = evaluate_fn(newborn, seed=seed)
        except Exception as exc:
            exc.member = i  # type: ignore[attr-defined]
            raise
        results.append(EvaluationResult(tuple(float(f) for f in fitness),
                                        getattr(newborn, "learned", None),
                                        dict(getattr(newborn, "stats", None) or {})))
    return results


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
