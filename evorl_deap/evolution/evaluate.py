"""The fitness function of Evo-RL: one individual's life, as a population of one.

:func:`evaluate` is :func:`~evorl_deap.evolution.life.lives` of a batch of one: the same loop,
and the same numbers, as :func:`~evorl_deap.evolution.batched.evaluate_population`. It sets
the learned state and the statistics on the individual; the loop carries them back from a
worker as :class:`EvaluationResult` (DEAP's ``toolbox.map`` returns only the fitness).
"""

from __future__ import annotations

from deap import gp

from evorl_deap.evolution.carry import FitnessValues
from evorl_deap.evolution.life import EvaluationResult, LifeSettings, lives, maturity

__all__ = ["EvaluationError", "EvaluationResult", "Newborn", "evaluate", "maturity"]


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

