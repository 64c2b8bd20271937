"""Evo-RL versions of DEAP's algorithms: ``from evorl_deap import algorithms`` as a drop-in.

:func:`eaMuPlusLambda` and :func:`eaMuCommaLambda` take DEAP's arguments, in DEAP's order, and
breed as DEAP does (``deap.algorithms.varOr``, then ``toolbox.select``). What changes is what
:func:`ea_evorl` guarantees: every offspring is newborn and evaluated, clones made by varOr's
reproduction branch included (DEAP skips them, which would freeze their learners); the learned
state and statistics come back from any ``toolbox.map``; and the run has a training-episode
budget, checkpoints that resume to the uninterrupted result, and the logbook columns of
:func:`ea_evorl`.

A parent that survives a (mu + lambda) generation keeps its fitness and its learned state, as
in DEAP: it is not retrained.
"""

from __future__ import annotations

from deap import algorithms as deap_algorithms

from evorl_deap.evolution.generations import check_probabilities
from evorl_deap.evolution.loop import (
    INHERITANCE,
    ea_evorl,
    mutate_learned_maybe,
    run_generations,
)

__all__ = ["INHERITANCE", "eaMuCommaLambda", "eaMuPlusLambda", "ea_evorl"]

#: The keywords of :func:`ea_evorl` that both loops take, with its meaning.
_RUN_OPTIONS = ("seed", "inheritance", "budget", "stop_when_solved", "checkpoint",
                "checkpoint_every", "checkpoint_seconds", "resume", "trust_checkpoint", "config",
                "on_generation", "tensorboard")


def _check(mu, lambda_, cxpb, mutpb, learned_mutpb, comma: bool, options: dict) -> None:
    for name, value in (("mu", mu), ("lambda_", lambda_)):
        if isinstance(value, bool) or int(value) != value or value < 1:
            raise ValueError(f"{name} must be an integer >= 1; got {value!r}")
    check_probabilities(cxpb=cxpb, mutpb=mutpb, learned_mutpb=learned_mutpb)
    if cxpb + mutpb > 1.0:
        raise ValueError(f"cxpb + mutpb must be <= 1 (varOr applies one operator per child); "
                         f"got {cxpb!r} + {mutpb!r}")
    if comma and lambda_ < mu:
        raise ValueError(f"lambda_ must be >= mu in (mu, lambda); got mu={mu!r}, "
                         f"lambda_={lambda_!r}")
    unknown = sorted(set(options) - set(_RUN_OPTIONS))
    if unknown:
        raise TypeError(f"unknown keyword(s) {unknown}; allowed: learned_mutpb and "
                        f"ea_evorl's {list(_RUN_OPTIONS)}")


def _mu_lambda(population, toolbox, mu, lambda_, cxpb, mutpb, ngen, stats, halloffame,
               verbose, comma: bool, learned_mutpb: float, options: dict):
    _check(mu, lambda_, cxpb, mutpb, learned_mutpb, comma, options)
    mu, lambda_ = int(mu), int(lambda_)

    def breed(population):
        offspring = deap_algorithms.varOr(population, toolbox, lambda_, cxpb, mutpb)
        return [mutate_learned_maybe(ind, toolbox, learned_mutpb) for ind in offspring]

    def survive(population, offspring):
        return toolbox.select(offspring if comma else population + offspring, mu)

    name = "mu_comma_lambda" if comma else "mu_plus_lambda"
    identity = (name, len(population), mu, lambda_, cxpb, mutpb, learned_mutpb, options.get("seed"),
                options.get("inheritance", "lamarckian"))
    return run_generations(population, toolbox, ngen, breed, lambda_, identity=identity,
                           stats=stats, halloffame=halloffame, verbose=verbose,
                           survive=survive, **options)


_OPTIONS_DOC = """
    :param learned_mutpb: probability that an offspring then gets ``toolbox.mutate_learned``
        (the learned-state mutation, independent of the tree's; the paper: 0.2), where the
        toolbox has that step.
    :param options: :func:`ea_evorl`'s run keywords, with its meaning: ``seed`` (serial and
        parallel maps give one logbook), ``inheritance``, ``budget``, ``stop_when_solved``,
        ``checkpoint``, ``checkpoint_every``, ``checkpoint_seconds``, ``resume``,
        ``trust_checkpoint``, ``config``, ``on_generation`` and ``tensorboard``.
    :returns: ``(population, logbook)``; the logbook has ``gen``, ``nevals`` (the offspring
        evaluated), cumulative training ``episodes`` and ``steps``, ``eval_steps`` and the
        statistics' chapters, as :func:`ea_evorl`'s.
"""


# DEAP's names, in camelCase: this module is a drop-in for deap.algorithms.
def eaMuPlusLambda(population, toolbox, mu: int, lambda_: int, cxpb: float, mutpb: float,
                   ngen: int, stats=None, halloffame=None, verbose: bool = __debug__, *,
                   learned_mutpb: float = 0.2, **options):
    return _mu_lambda(population, toolbox, mu, lambda_, cxpb, mutpb, ngen, stats, halloffame,
                      verbose, False, learned_mutpb, options)


def eaMuCommaLambda(population, toolbox, mu: int, lambda_: int, cxpb: float, mutpb: float,
                    ngen: int, stats=None, halloffame=None, verbose: bool = __debug__, *,
                    learned_mutpb: float = 0.2, **options):
    return _mu_lambda(population, toolbox, mu, lambda_, cxpb, mutpb, ngen, stats, halloffame,
                      verbose, True, learned_mutpb, options)


eaMuPlusLambda.__doc__ = """The (mu + lambda) Evo-RL loop, shaped like
    ``deap.algorithms.eaMuPlusLambda``.

    Generation 0 evaluates ``population``. Each later generation breeds ``lambda_`` offspring
    with ``deap.algorithms.varOr`` (crossover with probability ``cxpb``, else mutation with
    probability ``mutpb``, else a clone), evaluates *every* offspring (each one trains its
    learner in its own infancy), and selects the next ``mu`` individuals from parents and
    offspring with ``toolbox.select``.

    :param population: individuals with ``fitness`` and ``learned`` attributes.
    :param toolbox: as :func:`ea_evorl`'s (``evaluate``, ``mate``, ``mutate``, ``select``,
        ``clone``, ``map``; optionally ``evaluate_population``).
    :param mu: individuals selected for the next generation.
    :param lambda\\_: offspring bred per generation.
    :param cxpb: probability that an offspring is made by crossover.
    :param mutpb: probability that an offspring is made by mutation (``cxpb + mutpb <= 1``).
    :param ngen: generations after generation 0.
    :param stats: a DEAP ``Statistics`` (default :func:`~evorl_deap.default_stats`).
    :param halloffame: a DEAP ``HallOfFame``, updated with every generation's offspring; pass
        ``similar=same_agent``.
    :param verbose: print the logbook's stream.""" + _OPTIONS_DOC

eaMuCommaLambda.__doc__ = """The (mu, lambda) Evo-RL loop, shaped like
    ``deap.algorithms.eaMuCommaLambda``.

    As :func:`eaMuPlusLambda`, with its parameters and result, except that the next ``mu``
    individuals are selected from the ``lambda_`` offspring only (``lambda_ >= mu``): no
    parent survives its generation.
    """
