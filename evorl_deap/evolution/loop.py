"""``ea_evorl``: DEAP's ``eaSimple`` reshaped for the paper's life cycle.

Three differences from ``eaSimple`` matter. Every individual of every generation is newborn and
lives a whole life (infancy and maturity), clones included: re-evaluating only changed
individuals would freeze unchanged learners. The learned state comes back from ``toolbox.map``
explicitly, so no map loses it. And the run can be checkpointed, interrupted and resumed to the
exact result of an uninterrupted run.
"""

from __future__ import annotations

import os
import random
from functools import partial

import numpy as np
from deap import tools

from evorl_deap.evolution.generations import (
    INHERITANCE,
    check_probabilities,
    default_stats,
    run_generations,
)

# INHERITANCE, default_stats and run_generations stay importable from here, where they began.
__all__ = ["INHERITANCE", "default_stats", "ea_evorl", "mutate_learned_maybe", "run_generations",
           "same_agent"]


def same_agent(a, b) -> bool:
    """``similar=`` for a DEAP ``HallOfFame`` of agents: the same tree *and* learned state.

    DEAP's default (``operator.eq``) compares trees only, so a re-trained copy of a tree that
    scores better than the stored one would never enter the hall of fame.
    """
    if list(a) != list(b):
        return False
    la, lb = getattr(a, "learned", None), getattr(b, "learned", None)
    if la is None or lb is None:
        return la is lb
    return la.keys() == lb.keys() and all(np.array_equal(la[k], lb[k]) for k in la)


def mutate_learned_maybe(ind, toolbox, learned_mutpb: float):
    """``toolbox.mutate_learned(ind)`` with probability ``learned_mutpb`` (one draw from
    Python's ``random``), if the toolbox has that step; the individual either way.

    The breeding schemes call it once per child, after the tree's variation, so the learned
    state's mutation is independent of the tree's, as in the paper's protocol.
    """
    mutate_learned = getattr(toolbox, "mutate_learned", None)
    if mutate_learned is not None and random.random() < learned_mutpb:
        (ind,) = mutate_learned(ind)
    return ind


def _breed(toolbox, cxpb: float, mutpb: float, learned_mutpb: float, elitism: int,
           population):
    """eaSimple's breeding: select, clone, then its varAnd without invalidating fitness
    (everyone is re-evaluated anyway), each child's learned state mutated apart from its tree
    (:func:`mutate_learned_maybe`); with ``elitism``, copies of the best replace the first."""
    offspring = [toolbox.clone(ind) for ind in toolbox.select(population, len(population))]
    for i in range(1, len(offspring), 2):
        if random.random() < cxpb:
            offspring[i - 1], offspring[i] = toolbox.mate(offspring[i - 1], offspring[i])
    for i in range(len(offspring)):
        if random.random() < mutpb:
            (offspring[i],) = toolbox.mutate(offspring[i])
        offspring[i] = mutate_learned_maybe(offspring[i], toolbox, learned_mutpb)
    if elitism:
        offspring[:elitism] = [toolbox.clone(ind) for ind in tools.selBest(population, elitism)]
    return offspring


def ea_evorl(population, toolbox, cxpb: float, mutpb: float, ngen: int, stats=None,
             halloffame=None, verbose: bool = __debug__, *,
             seed: int | None = None, learned_mutpb: float = 0.2,
             inheritance: str = "lamarckian", elitism: int = 0,
             budget: int | None = None, stop_when_solved: bool = False,
             checkpoint: str | os.PathLike | None = None, checkpoint_every: int = 1,
             checkpoint_seconds: float = 0.0,
             resume: bool = False, trust_checkpoint: bool = False, config=None,
             on_generation=None, tensorboard: str | os.PathLike | None = None):
    """The Evo-RL loop, shaped like ``deap.algorithms.eaSimple``.

    Generation 0 evaluates ``population``; each later generation selects
    (``toolbox.select``), clones, mates (``toolbox.mate``, probability ``cxpb`` per pair),
    mutates the tree (``toolbox.mutate``, probability ``mutpb``) and, independently, the
    learned state (``toolbox.mutate_learned``, probability ``learned_mutpb``) and then
    evaluates *every* offspring: each one is newborn and trains its learner in its own infancy.

    :param population: individuals with ``fitness`` and ``learned`` attributes.
    :param toolbox: provides ``evaluate`` (called as ``evaluate(ind, seed=...)``, returning
        the fitness tuple and setting ``ind.learned`` and ``ind.stats``), ``mate``,
        ``mutate``, ``select``, ``clone`` and ``map``; optionally ``mutate_learned`` (see
        ``learned_mutpb``) and ``evaluate_population``: each generation goes through
        :func:`~evorl_deap.evolution.evaluate_generation` (which of the two evaluations it
        uses: :class:`~evorl_deap.evolution.EvaluationPair`).
    :param stats: a DEAP ``Statistics``; default :func:`default_stats` (fitness, instinct
        ratio, tree size).
    :param halloffame: a DEAP ``HallOfFame``; its copies keep their learned state. Pass
        ``similar=same_agent``: DEAP's default treats two agents with one tree as the same.
    :param seed: seeds Python's ``random`` at the start and derives every evaluation's seed from
        (seed, generation, index), so serial and parallel maps give one logbook. ``None``:
        evaluation seeds are drawn from ``random``.
    :param learned_mutpb: probability that a child gets ``toolbox.mutate_learned``
        (:func:`~evorl_deap.mut_learned`), drawn independently of the tree's ``mutpb`` (the
        paper: 0.2). Without a ``mutate_learned`` entry (EA-only toolboxes) nothing is drawn.
    :param inheritance: ``"lamarckian"`` (the paper: learned states are passed on) or
        ``"baldwinian"`` (every infancy starts fresh).
    :param elitism: copies of the best ``elitism`` individuals replace the first offspring (off
        by default, as in the paper; the copies are re-trained like every other newborn).
    :param budget: stop before a generation that would push the cumulative training episodes
        past ``budget`` (the paper: 60,000).
    :param stop_when_solved: stop after a generation whose best individual is ``solved``.
    :param checkpoint: a file written atomically every ``checkpoint_every`` generations, at the
        end, and on ``KeyboardInterrupt``.
    :param checkpoint_seconds: write a due checkpoint only once this many seconds have passed
        since the last one (0: every due one). The end and an interrupt still write the last
        generation, and the results do not depend on it; only a killed process loses more.
        A checkpoint holds every learned state (for Acrobot-v1's tabular learners, 2.2 MB an
        individual), so writing one each generation can cost much of a run's time.
    :param resume: continue from ``checkpoint`` if it exists; the result equals that of an
        uninterrupted run. Refused if the checkpoint's configuration differs, or if it is not
        signed with this user's key (see :mod:`evorl_deap.evolution.checkpoint`).
    :param trust_checkpoint: resume from a checkpoint signed with another key (one you moved
        from another machine); it is unpickled, so only for files you trust.
    :param config: anything whose ``repr`` identifies the run's settings (default: the loop's
        own arguments and ``toolbox.evaluate``); stored in and checked against checkpoints.
    :param on_generation: called as ``on_generation(gen, population, logbook)`` after each
        generation (progress bars, early plots).
    :param tensorboard: a folder for TensorBoard event files of every generation's statistics
        (needs the ``tensorboard`` extra), beside whatever ``on_generation`` writes.
    :returns: ``(population, logbook)``; the logbook has ``gen``, ``nevals``, cumulative
        training ``episodes`` and ``steps``, ``eval_steps`` and the statistics' chapters.
    """
    check_probabilities(cxpb=cxpb, mutpb=mutpb, learned_mutpb=learned_mutpb)
    if int(elitism) != elitism or not 0 <= elitism <= len(population):
        raise ValueError(f"elitism must be an integer in [0, {len(population)}]; got {elitism!r}")
    breed = partial(_breed, toolbox, cxpb, mutpb, learned_mutpb, elitism)
    return run_generations(
        population, toolbox, ngen, breed, len(population),
        identity=(len(population), cxpb, mutpb, learned_mutpb, seed, inheritance, elitism),
        config=config,
        stats=stats, halloffame=halloffame, verbose=verbose, seed=seed,
        inheritance=inheritance, budget=budget, stop_when_solved=stop_when_solved,
        checkpoint=checkpoint, checkpoint_every=checkpoint_every,
        checkpoint_seconds=checkpoint_seconds, resume=resume,
        trust_checkpoint=trust_checkpoint, on_generation=on_generation, tensorboard=tensorboard,
    )
