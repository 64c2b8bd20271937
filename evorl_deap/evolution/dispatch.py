"""How a generation's lives are handed to ``toolbox.map``: :func:`evaluate_generation`.

The one idea: a toolbox may carry two evaluations that give the same results, one per
individual (``evaluate``) and one for many at once (``evaluate_population``, cut into one
batch per worker of the map); :class:`EvaluationPair` says when the batched one stands in.
Each individual's seed depends only on the run seed, the generation and its position, so the
results never depend on the path or the cut.
"""

from __future__ import annotations

import random
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np

from evorl_deap.evolution.evaluate import Newborn, evaluate_chunk, evaluate_each
from evorl_deap.evolution.seeding import derive_seed

__all__ = ["EvaluationPair", "evaluate_generation", "generation_batches", "map_workers"]


@dataclass(frozen=True)
class EvaluationPair:
    """Two evaluations of one toolbox that give the same results: the contract between
    :func:`~evorl_deap.make_toolbox`, which records the pair it registered as
    ``toolbox.evaluation_pair``, and :func:`evaluate_generation`.

    The batched one stands in while ``toolbox.evaluate`` is still the pair's ``evaluate``: an
    ``evaluate`` registered later is used for every individual, with a warning, and an
    ``evaluate_population`` registered later is used as it is. A toolbox without
    ``evaluation_pair`` uses its ``evaluate_population`` whenever it has one.

    :param evaluate: ``evaluate(ind, seed=...)``, which sets ``ind.learned`` and
        ``ind.stats`` and returns the fitness.
    :param evaluate_population: ``evaluate_population(newborns, seeds)``, with the results
        ``evaluate`` gives each newborn with its seed.
    """

    evaluate: Callable
    evaluate_population: Callable

    def batch_for(self, toolbox) -> Callable | None:
        """The batched evaluation to use for ``toolbox``, or ``None``: evaluate one by one."""
        batch_fn = getattr(toolbox, "evaluate_population", None)
        if batch_fn is not self.evaluate_population:
            return batch_fn  # the user's own (or none at all)
        if getattr(toolbox, "evaluate", None) is self.evaluate:
            return batch_fn
        warnings.warn(
            "toolbox.evaluate was registered again after make_toolbox: evaluating each "
            "individual with it, not with toolbox.evaluate_population (unregister "
            "evaluate_population to silence this)", stacklevel=4,
        )
        return None


def map_workers(map_fn) -> int:
    """How many batches :func:`evaluate_generation` cuts a generation into: the map's
    ``workers`` attribute (1 if it has none or it is not a positive integer)."""
    workers = getattr(map_fn, "workers", 1)
    return max(int(workers), 1) if isinstance(workers, (int, np.integer)) else 1


def generation_batches(newborns, seeds, gen: int, workers: int) -> list[tuple]:
    """``(gen, start, newborns, seeds)`` jobs: the population cut into ``workers`` contiguous
    batches of near-equal size, none empty (the results do not depend on the cut)."""
    n = len(newborns)
    k = max(min(workers, n), 1)
    bounds = [round(j * n / k) for j in range(k + 1)]
    return [(gen, a, newborns[a:b], seeds[a:b]) for a, b in zip(bounds, bounds[1:]) if b > a]


def evaluate_generation(population, toolbox, gen: int, seed: int | None) -> tuple[int, int, int]:
    """Give every individual of ``population`` a whole life through ``toolbox.map``, and write
    its ``fitness.values``, ``learned`` state and ``stats`` back onto it.

    With a batched evaluation (``toolbox.evaluate_population``, see :class:`EvaluationPair`
    for when it is used) the population is cut into one batch per worker of the map
    (:func:`map_workers`, :func:`generation_batches`), each evaluated at once; else each
    individual is a batch of its own, evaluated with ``toolbox.evaluate``. Both give the same
    results.

    :param population: individuals with a ``fitness`` and, for inheritance, ``learned``.
    :param toolbox: a toolbox with ``evaluate`` and ``map`` (``make_toolbox``'s, or your own).
    :param gen: the generation number, part of each individual's evaluation seed.
    :param seed: the run seed: individual ``i`` is evaluated with
        ``derive_seed(seed, gen, i)``; ``None`` draws each from Python's ``random``.
    :returns: ``(training episodes, training steps, evaluation steps)`` of the generation.
    """
    seeds = [derive_seed(seed, gen, i) if seed is not None else random.getrandbits(63)
             for i in range(len(population))]
    newborns = [Newborn(ind, getattr(ind, "learned", None)) for ind in population]
    pair = getattr(toolbox, "evaluation_pair", None)
    batch_fn = (pair.batch_for(toolbox) if isinstance(pair, EvaluationPair)
                else getattr(toolbox, "evaluate_population", None))
    if batch_fn is None:  # one individual per batch, each evaluated on its own
        batch_fn, workers = partial(evaluate_each, toolbox.evaluate), len(newborns)
    else:
        workers = map_workers(toolbox.map)
    batches = generation_batches(newborns, seeds, gen, workers)
    results = [res for chunk in toolbox.map(partial(evaluate_chunk, batch_fn), batches)
               for res in chunk]
    for ind, res in zip(population, results):
        ind.fitness.values = res.fitness
        ind.learned = res.learned
        ind.stats = res.stats
    return tuple(sum(int(res.stats.get(key, 0)) for res in results)
                 for key in ("train_episodes", "train_steps", "eval_steps"))
