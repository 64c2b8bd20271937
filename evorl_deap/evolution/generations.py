"""The generation loop every breeding scheme shares: :func:`run_generations`.

:func:`~evorl_deap.ea_evorl` and the schemes of :mod:`evorl_deap.algorithms` differ only in how
they breed. Everything else lives here, once: generation 0, every later generation's
evaluation (:func:`~evorl_deap.evolution.dispatch.evaluate_generation`, which carries the
learned states back), the training-episode budget, the hall of fame, the logbook, and the
checkpoints, written so that a resumed run ends exactly as an uninterrupted one: a checkpoint
holds the population, the logbook, the counters and Python's and numpy's random states.
"""

from __future__ import annotations

import os
import random
import time
from functools import partial
from pathlib import Path

import numpy as np
from deap import tools

from evorl_deap.evolution.checkpoint import (
    fingerprint,
    load_checkpoint,
    random_states,
    restore_random_states,
    save_checkpoint,
)
from evorl_deap.evolution.dispatch import evaluate_generation
from evorl_deap.evolution.parallel import WorkerError
from evorl_deap.evolution.tensorboard_log import TensorBoardLog

__all__ = ["INHERITANCE", "check_probabilities", "default_stats", "run_generations"]


#: ``"lamarckian"``: children start from the merge of the parents' learned states (the paper);
#: ``"baldwinian"``: every infancy starts fresh, only the instinct is inherited.
INHERITANCE = ("lamarckian", "baldwinian")
#: The cumulative costs of a run: logbook columns and checkpoint entries.
_COUNTERS = ("episodes", "steps", "eval_steps")


def _fitness(ind) -> float:
    return ind.fitness.values[0]


def _instinct_ratio(ind) -> float:
    return float((getattr(ind, "stats", None) or {}).get("instinct_ratio", 0.0))


def default_stats() -> tools.MultiStatistics:
    """Fitness, instinct-ratio and tree-size statistics: the logbook's default chapters."""
    fitness = tools.Statistics(_fitness)
    fitness.register("avg", np.mean)
    fitness.register("std", np.std)
    fitness.register("min", np.min)
    fitness.register("max", np.max)
    instinct = tools.Statistics(_instinct_ratio)
    instinct.register("avg", np.mean)
    instinct.register("min", np.min)
    instinct.register("max", np.max)
    size = tools.Statistics(len)
    size.register("avg", np.mean)
    size.register("max", np.max)
    return tools.MultiStatistics(fitness=fitness, instinct=instinct, size=size)


def _set_headers(logbook: tools.Logbook, stats) -> None:
    """Columns for the printed stream: the counters, then each chapter's own statistics."""
    logbook.header = ["gen", "nevals", "episodes", "steps"] + (stats.fields if stats else [])
    if isinstance(stats, tools.MultiStatistics):
        for name, chapter in stats.items():
            logbook.chapters[name].header = chapter.fields


def _stable_repr(obj) -> str:
    """A repr without memory addresses, so a resumed process computes the same fingerprint."""
    if isinstance(obj, partial):
        args = ", ".join(_stable_repr(a) for a in obj.args)
        kws = ", ".join(f"{k}={_stable_repr(v)}" for k, v in sorted(obj.keywords.items()))
        return f"partial({_stable_repr(obj.func)}, {args}, {kws})"
    if hasattr(obj, "bt_spec"):
        return repr(obj.bt_spec)
    if callable(obj) and hasattr(obj, "__qualname__"):
        return f"{getattr(obj, '__module__', '')}.{obj.__qualname__}"
    text = repr(obj)
    return type(obj).__qualname__ if " at 0x" in text else text


def _check_sendable(toolbox) -> None:
    """Before generation 0: a map whose workers must unpickle the evaluation (a
    :class:`~evorl_deap.evolution.ProcessMap`) checks that they can, so an evaluation defined
    where the workers cannot find it fails now with one line instead of in a worker."""
    check = getattr(getattr(toolbox.map, "func", toolbox.map), "check", None)
    if check is None:
        return
    for name in ("evaluate", "evaluate_population"):
        fn = getattr(toolbox, name, None)
        if fn is not None:
            check(fn, f"toolbox.{name}")


def _worker_died(exc: WorkerError, last, checkpoint) -> WorkerError:
    """The one-line error of a run whose pool broke: the generation, and what is kept."""
    gen = 0 if last is None else last["gen"] + 1
    if checkpoint is None:
        kept = "the run kept no checkpoint (checkpoint=None)"
    elif last is None:
        kept = "no generation was checkpointed yet; start the run again"
    else:
        kept = (f"the checkpoint of generation {last['gen']} in {checkpoint} is intact; "
                f"resume the run (--resume, or resume=True)")
    return WorkerError(f"generation {gen} stopped: {exc}; {kept}")


def _projected(logbook: tools.Logbook, n_offspring: int) -> int:
    """Training episodes spent once the next generation is: so far, plus the last
    generation's cost per evaluation times ``n_offspring`` (read from the logbook, so a
    resumed run prices alike)."""
    last = logbook[-1]
    spent = last["episodes"] - (logbook[-2]["episodes"] if len(logbook) > 1 else 0)
    return last["episodes"] + max(-(-spent * n_offspring // max(last["nevals"], 1)), 1)


def check_probabilities(**probabilities: float) -> None:
    """Raise ``ValueError`` naming the first of the breeding probabilities outside [0, 1]."""
    for name, p in probabilities.items():
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"{name} must be in [0, 1]; got {p!r}")


def _check_run(population, toolbox, ngen, inheritance, budget, checkpoint_every) -> None:
    if not population:
        raise ValueError("population must hold at least one individual; got an empty one")
    if int(ngen) != ngen or ngen < 0:
        raise ValueError(f"ngen must be an integer >= 0; got {ngen!r}")
    if inheritance not in INHERITANCE:
        raise ValueError(f"inheritance must be one of {INHERITANCE}; got {inheritance!r}")
    if budget is not None and budget < 1:
        raise ValueError(f"budget must be >= 1 training episode or None; got {budget!r}")
    if int(checkpoint_every) != checkpoint_every or checkpoint_every < 1:
        raise ValueError(f"checkpoint_every must be an integer >= 1; got {checkpoint_every!r}")
    _check_sendable(toolbox)


def run_generations(
    population,
    toolbox,
    ngen: int,
    breed,
    n_offspring: int,
    *,
    identity: tuple = (),
    config=None,
    stats=None,
    halloffame=None,
    verbose: bool = False,
    seed: int | None = None,
    inheritance: str = "lamarckian",
    budget: int | None = None,
    stop_when_solved: bool = False,
    checkpoint: str | os.PathLike | None = None,
    checkpoint_every: int = 1,
    checkpoint_seconds: float = 0.0,
    resume: bool = False,
    trust_checkpoint: bool = False,
    on_generation=None,
    tensorboard: str | os.PathLike | None = None,
    survive=None,
):
    """The generation loop that :func:`ea_evorl` and :mod:`evorl_deap.algorithms` share.

    Everything but the breeding is here: generation 0, evaluation through ``toolbox.map``
    with the learned state carried back, the budget, the hall of fame, the logbook,
    checkpoints and resuming. The callers check their own breeding arguments.

    :param breed: ``breed(population) -> offspring``, a list of ``n_offspring`` new
        individuals; every one of them is evaluated (each is newborn).
    :param n_offspring: how many individuals ``breed`` returns (prices a generation for the
        budget before it is bred).
    :param identity: the caller's settings that a checkpoint must match (with ``config``,
        or ``toolbox.evaluate`` when ``config`` is ``None``).
    :param tensorboard: a folder for TensorBoard event files of every generation's row.
    :param survive: ``survive(population, offspring) -> next population`` (default: the
        offspring replace the population).
    :returns: ``(population, logbook)`` as :func:`ea_evorl`.
    """
    _check_run(population, toolbox, ngen, inheritance, budget, checkpoint_every)
    run = _Run(population, toolbox, stats, halloffame, verbose, checkpoint,
               _digest(identity, config, toolbox), seed, checkpoint_seconds)
    resumed = resume and checkpoint is not None and Path(checkpoint).exists()
    if resumed:
        run.resume(trust_checkpoint)
    elif seed is not None:
        random.seed(seed)
    board = None if tensorboard is None else TensorBoardLog(tensorboard)
    run.hooks = [hook for hook in (board, on_generation) if hook is not None]
    try:
        if not resumed:
            run.live(0, population)
            run.close_generation(0, population, save=True)
        for gen in range(run.gen + 1, ngen + 1):
            if stop_when_solved and run.solved():
                break
            if budget is not None and _projected(run.logbook, n_offspring) > budget:
                break
            offspring = breed(population)
            if inheritance == "baldwinian":
                for ind in offspring:
                    ind.learned = None
            run.live(gen, offspring)
            population[:] = offspring if survive is None else survive(population, offspring)
            run.close_generation(gen, offspring, save=gen % checkpoint_every == 0)
        run.save_last()  # a stop while it writes is met below, so the end is kept either way
    except KeyboardInterrupt:
        if run.save_last() and verbose:
            print(f"interrupted: checkpoint of generation {run.last['gen']} in {checkpoint}")
        raise
    except WorkerError as exc:
        run.save_last()
        raise _worker_died(exc, run.last, checkpoint) from None
    finally:
        if board is not None:
            board.close()
    return population, run.logbook


def _digest(identity: tuple, config, toolbox) -> str:
    """What a checkpoint must match: the caller's settings and ``config`` (default: the
    toolbox's ``evaluate``)."""
    return fingerprint(tuple(identity) + (
        _stable_repr(getattr(toolbox, "evaluate", None)) if config is None else config,
    ))


class _Run:
    """The state of one run of :func:`run_generations`: the population, the logbook, the
    cumulative counters and the last snapshot, which is what a checkpoint holds."""

    def __init__(self, population, toolbox, stats, halloffame, verbose, checkpoint, digest,
                 seed, checkpoint_seconds=0.0):
        self.population, self.toolbox, self.halloffame = population, toolbox, halloffame
        self.stats = default_stats() if stats is None else stats
        self.verbose, self.checkpoint, self.digest, self.seed = verbose, checkpoint, digest, seed
        self.logbook = tools.Logbook()
        _set_headers(self.logbook, self.stats)
        self.gen = 0
        self.counters = dict.fromkeys(_COUNTERS, 0)
        self.last = None
        self.hooks = []
        if not 0.0 <= checkpoint_seconds < float("inf"):
            raise ValueError(f"checkpoint_seconds must be a finite number >= 0; got "
                             f"{checkpoint_seconds!r}")
        self.checkpoint_seconds = checkpoint_seconds
        #: The generation the checkpoint file holds and when it was written (monotonic).
        self.saved_gen, self.saved_at = None, None

    def resume(self, trust: bool) -> None:
        state = load_checkpoint(self.checkpoint, self.digest, trust=trust)
        self.population[:] = state["population"]
        if self.halloffame is not None and state["halloffame"] is not None:
            self.halloffame.clear()
            self.halloffame.update(state["halloffame"])
        self.logbook = state["logbook"]
        self.gen = state["gen"]
        self.counters = {name: state[name] for name in _COUNTERS}
        restore_random_states(state["random"])
        self.last = self.snapshot(self.gen)
        self.saved_gen, self.saved_at = self.gen, time.monotonic()
        if self.verbose:
            print(f"resumed from {self.checkpoint} at generation {self.gen}")

    def live(self, gen: int, individuals) -> None:
        """Evaluate ``individuals`` as generation ``gen`` and add their cost to the counters."""
        costs = evaluate_generation(individuals, self.toolbox, gen, self.seed)
        for name, cost in zip(_COUNTERS, costs):
            self.counters[name] += cost

    def close_generation(self, gen: int, evaluated, save: bool) -> None:
        """The hall of fame, the logbook's row, the snapshot (saved if ``save``), the hook."""
        if self.halloffame is not None:
            self.halloffame.update(evaluated)
        row = self.stats.compile(self.population) if self.stats else {}
        self.logbook.record(gen=gen, nevals=len(evaluated), **self.counters, **row)
        if self.verbose:
            print(self.logbook.stream, flush=True)
        self.gen = gen
        self.last = self.snapshot(gen)
        if save and self.checkpoint is not None and (
                self.saved_at is None
                or time.monotonic() - self.saved_at >= self.checkpoint_seconds):
            self._write()
        for hook in self.hooks:
            hook(gen, self.population, self.logbook)

    def snapshot(self, gen: int) -> dict:
        """What a checkpoint of generation ``gen`` holds, as it is now. The population is
        copied: the loop replaces its members in place before the next generation closes."""
        return {
            "gen": gen,
            "population": list(self.population),
            "halloffame": list(self.halloffame) if self.halloffame is not None else None,
            "logbook": self.logbook,
            **self.counters,
            "random": random_states(),
        }

    def save_last(self) -> bool:
        """Bring the checkpoint up to the last snapshot, if there are both (nothing to write
        where it holds that generation already); whether the checkpoint holds it."""
        if self.checkpoint is None or self.last is None:
            return False
        if self.saved_gen != self.last["gen"]:
            self._write()
        return True

    def _write(self) -> None:
        save_checkpoint(self.checkpoint, _rows_until(self.last), self.digest)
        self.saved_gen, self.saved_at = self.last["gen"], time.monotonic()

    def solved(self) -> bool:
        return any((getattr(ind, "stats", None) or {}).get("solved", False)
                   for ind in self.population)


def _rows_until(snapshot: dict) -> dict:
    """``snapshot`` with its logbook cut to the rows up to its generation: the logbook is the
    run's own, so a stop after the next generation's row went in but before that generation
    closed leaves the row there (cut only then, so a checkpoint copies nothing otherwise)."""
    logbook, gen = snapshot["logbook"], snapshot["gen"]
    keep = len(logbook)
    while keep and logbook[keep - 1]["gen"] > gen:
        keep -= 1
    if keep == len(logbook):
        return snapshot
    return {**snapshot, "logbook": _head(logbook, keep)}


def _head(logbook: tools.Logbook, rows: int) -> tools.Logbook:
    """A new logbook of the first ``rows`` rows of ``logbook`` and of each of its chapters."""
    head = tools.Logbook()
    head.header = logbook.header
    head.log_header = logbook.log_header
    head.extend(logbook[:rows])
    # ``stream`` goes on from where it was, in the columns' widths so far.
    head.buffindex = min(logbook.buffindex, rows)
    head.columns_len = None if logbook.columns_len is None else list(logbook.columns_len)
    for name, chapter in logbook.chapters.items():
        head.chapters[name] = _head(chapter, rows)
    return head
