"""The fitness function of Evo-RL, an individual's life, and its faces for the loop.

:func:`evaluate` (DEAP's ``toolbox.evaluate``) is :func:`~evorl_deap.evolution.life.lives` of a
batch of one, :func:`evaluate_population` of a batch of many: the same loop, and the same
numbers, since a result depends only on the individual and its seed. ``evaluate`` sets the
learned state and the statistics on the individual; the loop carries them back from a worker
as :class:`EvaluationResult` records (DEAP's ``toolbox.map`` returns only the fitness), a batch
at a time (:func:`evaluate_chunk`: a batched evaluation, or :func:`evaluate_each` of a
per-individual one).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from deap import gp

from evorl_deap.evolution.carry import FitnessValues
from evorl_deap.evolution.life import EvaluationResult, LifeSettings, lives, maturity
from evorl_deap.kernels import interrupt_in

__all__ = ["EvaluationError", "EvaluationResult", "Newborn", "evaluate", "evaluate_chunk",
           "evaluate_each", "evaluate_population", "maturity"]


class Newborn(gp.PrimitiveTree):
    """The tree and inherited state of one individual, as sent to a worker.

    A plain class of this module rather than the user's ``creator`` class: ``creator`` classes
    exist only in processes that created them, so a spawned worker could not unpickle them.
    """

    def __init__(self, content, learned=None):
        super().__init__(content)
        self.learned = learned
        self.stats = None


class EvaluationError(RuntimeError):
    """An evaluation failed; the message names the generation, the index and the tree."""


def evaluate(
    individual,
    pset,
    env_id: str,
    learner=None,
    rewardless: float = 0.0,
    infancy_episodes: int = 10,
    eval_episodes: int = 100,
    seed: int | None = None,
    *,
    mask_seed: int | None = None,
    bins=None,
    ranges=None,
    default_action: int | None = None,
    env_kwargs: dict | None = None,
) -> tuple[float]:
    """Evo-RL fitness: infancy on the rewardless env, then greedy maturity on the true reward.

    The other arguments (``rewardless`` to ``env_kwargs``) are the fields of
    :class:`~evorl_deap.evolution.life.LifeSettings`, documented and checked there.

    :param individual: a ``gp.PrimitiveTree`` (the instinct) with a ``learned`` attribute
        (``None`` for a fresh learner, else the inherited state).
    :param pset: the primitive set the tree was built from (:func:`~evorl_deap.make_pset`).
    :param env_id: a gymnasium id, e.g. ``"CartPole-v0"``.
    :param learner: a learner config (``QLearner()``, ``DQNLearner()``, ``PPOLearner()``), or
        ``None`` for EA-only: no infancy, silent ticks take ``default_action``.
    :param seed: seeds the infancy env, the learner and the maturity envs. ``None`` (what
        DEAP's stock algorithms pass) draws one from Python's ``random``, so ``random.seed``
        still makes a run repeatable and every call sees new episodes.
    :returns: ``(mean maturity return,)``; sets ``individual.learned`` and ``individual.stats``.
        From a worker process, only a map that carries them back keeps the two
        (:mod:`~evorl_deap.evolution.carry`); any other warns once that they are lost.
    """
    settings = LifeSettings(learner, rewardless, infancy_episodes, eval_episodes, mask_seed,
                            bins, ranges, default_action, env_kwargs)
    result = lives([individual], [seed], pset=pset, env_id=env_id, settings=settings)[0]
    individual.learned = result.learned
    individual.stats = result.stats
    return FitnessValues(result.fitness)


def evaluate_population(newborns: Sequence[Any], seeds: Sequence[int | None], *, pset,
                        env_id: str, **settings) -> list[EvaluationResult]:
    """Evaluate many individuals at once, each as
    :func:`evaluate` with ``seed=seeds[i]`` and the same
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
    :returns: one :class:`EvaluationResult` per newborn, in order.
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
    :class:`EvaluationError` naming the generation and, where
    the failure belongs to one individual, its index and tree; but a ``KeyboardInterrupt``
    that compiled code (a user's numba env, say) handed back inside a ``SystemError``
    (:func:`~evorl_deap.kernels.interrupt_in`) is raised as itself, so the run stops as on
    Ctrl-C anywhere else.
    """
    generation, start, newborns, seeds = job
    try:
        results = list(evaluate_population_fn(newborns, seeds))
        if len(results) != len(newborns):
            raise ValueError(f"evaluate_population returned {len(results)} results for "
                             f"{len(newborns)} newborns")
        return results
    except Exception as exc:
        stop = interrupt_in(exc)  # Ctrl-C inside compiled code is a stop, not a failure
        if stop is not None:
            raise stop from None
        member = getattr(exc, "member", None)
        if member is not None and 0 <= member < len(newborns):
            who = f"individual {start + member} ({newborns[member]})"
        else:
            who = f"individuals {start}..{start + len(newborns) - 1} (a batch)"
        raise EvaluationError(
            f"evaluation failed at generation {generation}, {who}: "
            f"{type(exc).__name__}: {exc}"
        ) from exc
