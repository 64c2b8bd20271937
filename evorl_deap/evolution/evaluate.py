"""The fitness function of Evo-RL: one individual's life, as a population of one.

``evaluate`` compiles the individual's behaviour tree into an instinct, builds its learner
from the inherited state (or fresh), trains the learner for ``infancy_episodes`` on the
rewardless environment, then scores the greedy agent on the true reward over
``eval_episodes`` episodes run side by side. It is :func:`~evorl_deap.evolution.life.lives`
of a batch of one: the same loop, and the same numbers, as the population-batched
evaluation (:func:`~evorl_deap.evolution.batched.evaluate_population`).

DEAP's ``toolbox.map`` returns only what the evaluation returns, so the learned state and the
statistics are also part of an :class:`EvaluationResult` that the loop carries back
(:func:`evaluate_job`); :func:`evaluate` sets them on the individual for direct callers.
"""

from __future__ import annotations

import random

from deap import gp

from evorl_deap.evolution.carry import FitnessValues
from evorl_deap.evolution.life import EvaluationResult, LifeSettings, lives, maturity

__all__ = [
    "EvaluationError", "EvaluationResult", "Newborn", "evaluate", "evaluate_job", "maturity",
]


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

    :param individual: a ``gp.PrimitiveTree`` (the instinct) with a ``learned`` attribute
        (``None`` for a fresh learner, else the inherited state).
    :param pset: the primitive set the tree was built from (:func:`~evorl_deap.make_pset`).
    :param env_id: a gymnasium id, e.g. ``"CartPole-v0"``.
    :param learner: a learner config (``QLearner()``, ``DQNLearner()``, ``PPOLearner()``), or
        ``None`` for EA-only: no infancy, silent ticks take ``default_action``.
    :param rewardless: share of the state bins that give no reward feedback during infancy.
    :param infancy_episodes: training episodes (the paper: 10). EA-only spends none; its one
        counted "training episode" per evaluation is reported in ``stats``.
    :param eval_episodes: greedy maturity episodes that make the fitness (the paper: 100).
    :param seed: seeds the infancy env, the learner and the maturity envs. ``None`` (what
        DEAP's stock algorithms pass) draws one from Python's ``random``, so ``random.seed``
        still makes a run repeatable and every call sees new episodes.
    :param mask_seed: chooses the rewardless bins; the same for every individual of a run
        (default: 0, one fixed problem).
    :param bins: bins per dimension of the rewardless mask (and the Q-learner's states).
    :param ranges: clipping ranges for unbounded dimensions.
    :param default_action: the EA-only action for silent ticks (default: the pset's).
    :param env_kwargs: keyword arguments for ``gym.make`` (e.g. ``{"is_slippery": False}``,
        ``{"max_episode_steps": 50}``), for the infancy and the maturity environments.
    :returns: ``(mean maturity return,)``; sets ``individual.learned`` and ``individual.stats``.
        From a worker process, only a map that carries them back keeps the two
        (:mod:`~evorl_deap.evolution.carry`); any other warns once that they are lost.
    """
    settings = LifeSettings(learner, rewardless, infancy_episodes, eval_episodes, mask_seed,
                            bins, ranges, default_action, env_kwargs)
    if seed is None:
        seed = random.getrandbits(63)
    result = lives([individual], [seed], pset=pset, env_id=env_id, settings=settings)[0]
    individual.learned = result.learned
    individual.stats = result.stats
    return FitnessValues(result.fitness)


def evaluate_job(evaluate_fn, job) -> EvaluationResult:
    """Run one evaluation for the loop and return everything it produced.

    ``job`` is ``(generation, index, individual, seed)``. Any exception is re-raised as an
    :class:`EvaluationError` naming the generation, the index and the tree, so that the failure
    reads the same from a worker process as from the main one.
    """
    generation, index, individual, seed = job
    try:
        if seed is None:
            fitness = evaluate_fn(individual)
        else:
            fitness = evaluate_fn(individual, seed=seed)
    except Exception as exc:
        raise EvaluationError(
            f"evaluation failed at generation {generation}, individual {index} "
            f"({individual}): {type(exc).__name__}: {exc}"
        ) from exc
    return EvaluationResult(
        tuple(float(f) for f in fitness),
        getattr(individual, "learned", None),
        dict(getattr(individual, "stats", None) or {}),
    )
