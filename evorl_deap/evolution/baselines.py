"""The paper's baselines at equal budget: EA-only and RL-only.

EA-only is :func:`~evorl_deap.ea_evorl` with no learner (trees without ``learn``; silent ticks
take the pset's default action), each evaluation counted as one training episode, as the paper
counts 2,000 generations of 30. RL-only is the learner alone on the rewardless environment for
the whole budget, scored greedily on the true reward every ``eval_every`` episodes (default 10:
the paper's RL-only ``@N`` values are multiples of 10). Both write the Evo-RL logbook's
columns, so the three methods plot on one axis of training episodes.

An evaluation only watches: RL-only trains as one uninterrupted run of ``budget`` episodes
(the learner's ``finish`` is called once, at the end), so the learned state does not depend on
``eval_every``. Each evaluation is the batched maturity (all ``eval_episodes`` greedy episodes
side by side), which keeps frequent evaluations cheap. A run is a lockstep of one
(:func:`~evorl_deap.evolution.rl_lockstep.rl_only_lockstep`, which trains many runs at once
with the same results each).

RL-only checkpoints (``checkpoint=``) after every ``checkpoint_every``-th evaluation and at
the end: the learner (with its replay buffer, optimizer and pending rollout), the random
streams, the logbook and the counters, so ``resume=True`` continues exactly where the run
stopped.
"""

from __future__ import annotations

import dataclasses
import inspect

import numpy as np

from evorl_deap.evolution.rl_lockstep import rl_only_lockstep
from evorl_deap.evolution.toolbox import evolve, make_toolbox

__all__ = ["SilentInstinct", "ea_only", "rl_only"]


class SilentInstinct:
    """An instinct that never claims a state: the learner decides everywhere."""

    def __call__(self, obs) -> None:
        return None

    def batch(self, obs):
        n = len(obs)
        return np.full(n, -1, dtype=np.int64), np.zeros(n, dtype=bool)


def ea_only(env_id: str, budget: int, seed: int | None = None, *, preset: str = "paper",
            verbose: bool = False, **kwargs):
    """EA-only at a budget of ``budget`` evaluations (one "training episode" each).

    :param kwargs: any keyword argument of :func:`~evorl_deap.make_toolbox` (including every
        :class:`~evorl_deap.Preset` field, e.g. ``max_size=10``, and ``env_kwargs``) or of
        :func:`~evorl_deap.evolve` and :func:`~evorl_deap.ea_evorl` (``checkpoint``, ...).
    :returns: ``(population, logbook, hall_of_fame)``.
    :raises TypeError: naming the keyword arguments that none of those accept.
    """
    toolbox_names, run_names = _keyword_names()
    unknown = sorted(set(kwargs) - toolbox_names - run_names)
    if unknown:
        raise TypeError(f"ea_only got unknown keyword argument(s) {unknown}; allowed (from "
                        f"make_toolbox, Preset, evolve and ea_evorl): "
                        f"{sorted(toolbox_names | run_names)}")
    toolbox = make_toolbox(env_id, learner=None, seed=seed, preset=preset,
                           **{k: kwargs.pop(k) for k in list(kwargs) if k in toolbox_names})
    try:
        ngen = budget // toolbox.settings.params.population_size + 1
        return evolve(toolbox, ngen=ngen, budget=budget, verbose=verbose, **kwargs)
    finally:
        toolbox.close()


# Arguments ea_only sets itself, so a caller cannot pass them through.
_OWN_TOOLBOX = {"env_id", "learner", "seed", "preset", "overrides"}
_OWN_RUN = {"population", "toolbox", "cxpb", "mutpb", "ngen", "budget", "verbose", "seed",
            "kwargs"}


def _keyword_names() -> tuple[set[str], set[str]]:
    """Keyword names ``make_toolbox`` takes (with the Preset fields) and those ``evolve`` and
    ``ea_evorl`` take, read from their signatures so no list is kept by hand."""
    from evorl_deap.evolution.loop import ea_evorl
    from evorl_deap.evolution.toolbox import Preset

    def named(fn) -> set[str]:
        return set(inspect.signature(fn).parameters)

    toolbox = (named(make_toolbox) - _OWN_TOOLBOX) | {f.name for f in dataclasses.fields(Preset)}
    run = (named(evolve) | named(ea_evorl)) - _OWN_RUN - toolbox
    return toolbox, run


def rl_only(env_id: str, learner="q", budget: int = 60_000, rewardless: float = 0.0,
            seed: int | None = None, *, verbose: bool = False, on_eval=None, **kwargs):
    """Train one learner alone for ``budget`` episodes on the rewardless environment: the
    lockstep of one run ``(rewardless, seed)``.

    :param seed: the run's seed (``None``: 0).
    :param verbose: print a line at each evaluation.
    :param on_eval: called as ``on_eval(point, logbook)`` after each evaluation and its
        checkpoint (an exception there stops the run, which can then resume).
    :param kwargs: the keyword arguments of
        :func:`~evorl_deap.evolution.rl_lockstep.rl_only_lockstep` (``eval_every``,
        ``eval_episodes``, ``exploration``, ``bins``, ``ranges``, ``env_kwargs``,
        ``learner_kwargs``, ``stop_when_solved``, ``checkpoint``, ``checkpoint_every``,
        ``resume``, ``trust_checkpoint``), documented there.
    :returns: ``(learned_state, logbook)``; the logbook's ``fitness`` chapter holds the mean
        greedy return (a population of one: avg = min = max).
    """
    def report(member: int, point: int, logbook) -> None:
        if verbose:
            row = logbook[-1]
            print(f"episodes {row['episodes']:>7d}  steps {row['steps']:>9d}  greedy return "
                  f"{logbook.chapters['fitness'][-1]['max']:9.2f}", flush=True)
        if on_eval is not None:
            on_eval(point, logbook)

    if on_eval is not None and not callable(on_eval):
        raise TypeError(f"on_eval must be callable; got {on_eval!r}")
    if seed is not None and (isinstance(seed, bool) or int(seed) != seed):
        raise ValueError(f"seed must be an integer or None; got {seed!r}")
    ((state, logbook),) = rl_only_lockstep(
        env_id, learner, [(rewardless, 0 if seed is None else int(seed))], budget,
        on_eval=report, **kwargs)
    return state, logbook
