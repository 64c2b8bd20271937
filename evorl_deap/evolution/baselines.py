"""The paper's baselines at equal budget: EA-only and RL-only.

EA-only is :func:`~evorl_deap.ea_evorl` with no learner (trees without ``learn``; silent ticks
take the pset's default action), each evaluation counted as one training episode, as the paper
counts 2,000 generations of 30. RL-only is the learner alone on the rewardless environment for
the whole budget, scored greedily on the true reward every ``eval_every`` episodes (default 10:
the paper's RL-only ``@N`` values are multiples of 10). Both write the Evo-RL logbook's
columns, so the three methods plot on one axis of training episodes.

An evaluation only watches: RL-only trains as one uninterrupted run of ``budget`` episodes
(the learner's ``finish`` is called once, at the end), so the learned state does not depend on
``eval_every``. Each evaluation is the batched maturity (``maturity``: all
``eval_episodes`` greedy episodes side by side), which keeps frequent evaluations cheap.

RL-only checkpoints (``checkpoint=``) after every ``checkpoint_every``-th evaluation and at
the end: the live learner (with its replay buffer, optimizer and pending rollout), the
environment with its random stream, the logbook and the counters, so ``resume=True``
continues exactly where the run stopped.
"""

from __future__ import annotations

import dataclasses
import inspect
from pathlib import Path

import numpy as np
from deap import tools

from evorl_deap.envs import gym_kwargs_for, make_env
from evorl_deap.evolution.checkpoint import (
    fingerprint,
    load_checkpoint,
    random_states,
    restore_random_states,
    save_checkpoint,
)
from evorl_deap.evolution.evaluate import maturity
from evorl_deap.evolution.seeding import derive_seed
from evorl_deap.evolution.toolbox import evolve, make_toolbox, resolve_learner
from evorl_deap.learners import run_episode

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


def rl_only(
    env_id: str,
    learner="q",
    budget: int = 60_000,
    rewardless: float = 0.0,
    seed: int | None = None,
    *,
    eval_every: int = 10,
    eval_episodes: int = 100,
    exploration: str | None = None,
    bins=None,
    ranges=None,
    env_kwargs: dict | None = None,
    learner_kwargs: dict | None = None,
    stop_when_solved: bool = False,
    verbose: bool = False,
    checkpoint=None,
    checkpoint_every: int = 1,
    resume: bool = False,
    trust_checkpoint: bool = False,
    on_eval=None,
):
    """Train one learner alone for ``budget`` episodes on the rewardless environment.

    :param env_kwargs: keyword arguments for ``gym.make`` (see :func:`~evorl_deap.make_env`).
    :param learner_kwargs: fields of the learner config (see
        :func:`~evorl_deap.evolution.toolbox.resolve_learner`).
    :param eval_every: training episodes between greedy evaluations on the true reward
        (default 10, so that ``@N`` resolves to 10 episodes, as in the paper's RL-only
        cells); the learned state is the same for any value.
    :param checkpoint: a file written atomically after every ``checkpoint_every``-th
        evaluation and after the last one (``None``: none).
    :param checkpoint_every: evaluations between checkpoints (an interrupted run resumes from
        the last one written).
    :param resume: continue from ``checkpoint`` if it exists (same settings required; a
        checkpoint of other settings raises :class:`~evorl_deap.evolution.CheckpointError`, as
        does one not signed with this user's key).
    :param trust_checkpoint: resume from a checkpoint signed with another key.
    :param on_eval: called as ``on_eval(point, logbook)`` after each evaluation and its
        checkpoint (an exception there stops the run, which can then resume).
    :returns: ``(learned_state, logbook)``; the logbook's ``fitness`` chapter holds the mean
        greedy return (a population of one: avg = min = max).
    """
    if int(budget) != budget or budget < 1:
        raise ValueError(f"budget must be an integer >= 1; got {budget!r}")
    if int(eval_every) != eval_every or eval_every < 1:
        raise ValueError(f"eval_every must be an integer >= 1; got {eval_every!r}")
    if int(checkpoint_every) != checkpoint_every or checkpoint_every < 1:
        raise ValueError(f"checkpoint_every must be an integer >= 1; got {checkpoint_every!r}")
    config = resolve_learner(learner, exploration, learner_kwargs)
    env_kwargs = gym_kwargs_for(env_id, env_kwargs)
    if config is None:
        raise ValueError("rl_only needs a learner; got None (use ea_only for EA-only)")
    if resume and checkpoint is None:
        raise ValueError("resume=True needs a checkpoint path")
    if on_eval is not None and not callable(on_eval):
        raise TypeError(f"on_eval must be callable; got {on_eval!r}")
    base = 0 if seed is None else seed
    digest = fingerprint(("rl_only", env_id, config, int(budget), float(rewardless), base,
                          int(eval_every), int(eval_episodes), bins, ranges)
                         + ((sorted(env_kwargs.items()),) if env_kwargs else ()))
    if resume and Path(checkpoint).exists():
        saved = load_checkpoint(checkpoint, digest, trust=trust_checkpoint)
        env, live, logbook = saved["env"], saved["learner"], saved["logbook"]
        episodes, steps, eval_steps, point = saved["counters"]
        restore_random_states(saved["random"])
    else:
        env = make_env(env_id, rewardless, seed=derive_seed(base, 0), mask_seed=base,
                       bins=bins, ranges=ranges, **env_kwargs)
        live = config.build(env.observation_space, env.action_space, seed=derive_seed(base, 1),
                            binning=env.binning, env_id=env_id)
        logbook = tools.Logbook()
        logbook.header = ["gen", "nevals", "episodes", "steps", "eval_steps", "fitness",
                          "instinct", "size"]
        episodes = steps = eval_steps = point = 0
    instinct = SilentInstinct()
    threshold = env.spec.reward_threshold if env.spec is not None else None
    try:
        while episodes < budget:
            if stop_when_solved and logbook and threshold is not None \
                    and logbook.chapters["fitness"][-1]["max"] >= threshold:
                break
            chunk = min(eval_every, budget - episodes)
            for _ in range(chunk):
                first = episodes == 0
                steps += run_episode(env, live, None,
                                     seed=derive_seed(base, 2) if first else None).steps
                episodes += 1
            if episodes >= budget:
                live.finish()  # the end of training: flush what is pending (PPO's rollout)
            returns, es, _ = maturity(instinct, live, env_id, eval_episodes,
                                      derive_seed(base, 3, point), bins=bins, ranges=ranges,
                                      **env_kwargs)
            eval_steps += es
            mean = float(returns.mean())
            logbook.record(
                gen=point, nevals=1, episodes=episodes, steps=steps, eval_steps=eval_steps,
                fitness={"avg": mean, "std": 0.0, "min": mean, "max": mean},
                instinct={"avg": 0.0, "min": 0.0, "max": 0.0},
                size={"avg": 0.0, "max": 0.0},
            )
            if verbose:
                print(f"episodes {episodes:>7d}  steps {steps:>9d}  greedy return {mean:9.2f}",
                      flush=True)
            point += 1
            if checkpoint is not None and (point % checkpoint_every == 0 or episodes >= budget):
                save_checkpoint(checkpoint, {
                    "env": env, "learner": live, "logbook": logbook,
                    "counters": (episodes, steps, eval_steps, point), "random": random_states(),
                }, digest)
            if on_eval is not None:
                on_eval(point - 1, logbook)
    finally:
        env.close()
    return live.get_state(), logbook
