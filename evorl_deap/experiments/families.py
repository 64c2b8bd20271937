"""How each family of methods runs in its run folder, and what it leaves there.

Evo-RL (``eq``, ``edqn``, ``eppo``) and EA-only (``ea``) evolve a population through
:func:`~evorl_deap.make_toolbox` and :func:`~evorl_deap.evolve`, checkpointed after a
generation at most every ``CHECKPOINT_SECONDS`` (and at the end and on Ctrl-C), and keep
the best individual's tree (text, indented, dot, picture) and learned state. RL-only (``q``,
``dqn``, ``ppo``) trains one learner through :func:`~evorl_deap.rl_only`, evaluated every 10
training episodes and checkpointed once per generation's worth of episodes, and keeps its
learned state. Either way the final agent is
re-scored on fresh episodes (:mod:`~evorl_deap.experiments.rescoring`); the two return the same
``(logbook, best)`` pair, ``best`` being the summary's fields about the final agent.
"""

from __future__ import annotations

import contextlib
import dataclasses
from pathlib import Path
from typing import Any

from evorl_deap.bt import compile_bt, make_pset
from evorl_deap.envs import gym_kwargs_for, make_env
from evorl_deap.evolution import PRESETS, SilentInstinct, evolve, make_toolbox, rl_only
from evorl_deap.evolution.tensorboard_log import TensorBoardLog
from evorl_deap.evolution.toolbox import resolve_learner
from evorl_deap.experiments import folder as fs
from evorl_deap.experiments.parallel import sigint_ignored
from evorl_deap.experiments.progress import Progress
from evorl_deap.experiments.rescoring import live_learner, rescore, rescore_seed
from evorl_deap.experiments.spec import RunConfig
from evorl_deap.learners import save_state

__all__ = ["check_runnable", "resolved_config", "rl_final", "run_evolution", "run_rl"]


def resolved_config(config: RunConfig, toolbox=None) -> dict[str, Any]:
    """``config.json``: the configuration, what it resolves to (family, generations, the
    preset's parameters and, from ``toolbox``, the learner), and this package's version."""
    from evorl_deap import __version__

    data: dict[str, Any] = {
        "run": config.to_dict(),
        "name": config.name,
        "family": config.family,
        "ngen": config.ngen,
        "generation_cost": config.generation_cost,
        "eval_every": config.eval_every,
        "preset_params": dataclasses.asdict(PRESETS[config.preset]),
        "evorl_deap": __version__,
    }
    if toolbox is not None:
        s = toolbox.settings
        data["preset_params"] = dataclasses.asdict(s.params)
        data["learner"] = repr(s.learner)
    return data


def _env_kwargs(config: RunConfig) -> dict[str, Any]:
    """What ``make_env`` / ``maturity`` need to recreate the run's environment: its ``bins``
    and gym keyword arguments, with the default episode cap where the env has none."""
    return {"bins": config.bins, **gym_kwargs_for(config.env_id, dict(config.env_kwargs))}


#: Seconds of an evolving run between two checkpoints at least. A checkpoint holds every
#: individual's learned state, which for tabular learners on six-dimensional observations can
#: take longer to write than a generation takes to run (docs/design.rst, "Checkpoints").
CHECKPOINT_SECONDS = 30.0


def check_runnable(config: RunConfig) -> None:
    """Build what the run needs from its environment (the primitive set, the learner) and
    discard it, so a configuration that cannot run fails before its folder is touched.

    :raises ValueError: or ``TypeError``, e.g. a tabular learner on continuous actions.
    """
    env = make_env(config.env_id, **_env_kwargs(config))
    try:
        if config.family != "rl":
            make_pset(env)
        if config.learner is not None:
            cfg = resolve_learner(config.learner, PRESETS[config.preset].exploration,
                                  config.learner_kwargs)
            cfg.build(env.observation_space, env.action_space, seed=0, binning=env.binning,
                      env_id=config.env_id)
    finally:
        env.close()


def run_evolution(config: RunConfig, folder: Path, resume: bool, progress: Progress,
                  workers: int, ray_address: str | None, trust: bool = False, tensorboard=None):
    """Evolve ``config`` (Evo-RL or EA-only) in ``folder``; write the best individual's files
    and return ``(logbook, best)``.

    :param workers: processes for each generation's evaluations; ``ray_address``: a Ray
        cluster instead.
    :param trust: resume from a checkpoint signed with another key.
    """
    with sigint_ignored():
        toolbox = make_toolbox(
            config.env_id, learner=config.learner, rewardless=config.rewardless,
            seed=config.seed, preset=config.preset, workers=workers, ray_address=ray_address,
            population_size=config.population_size, infancy_episodes=config.infancy_episodes,
            eval_episodes=config.eval_episodes, **config.toolbox_kwargs,
        )
    fs.write_json(folder / fs.CONFIG, resolved_config(config, toolbox))
    pmap = getattr(toolbox.map, "func", None)
    with contextlib.ExitStack() as stack:
        if hasattr(pmap, "__exit__"):
            stack.enter_context(pmap)  # a pool is terminated, not joined, on Ctrl-C
        pop, logbook, hof = evolve(
            toolbox, ngen=config.ngen, budget=config.budget, verbose=False,
            checkpoint=folder / fs.CHECKPOINT, checkpoint_seconds=CHECKPOINT_SECONDS,
            resume=resume, trust_checkpoint=trust,
            on_generation=progress.on_generation, tensorboard=tensorboard,
            stop_when_solved=config.stop_when_solved,
        )
    best = hof[0]
    (folder / fs.TREE).write_text(str(best) + "\n")
    from evorl_deap.bt import render

    (folder / fs.TREE_RENDER).write_text(render(best, toolbox.pset) + "\n")
    (folder / fs.TREE_DOT).write_text(render(best, toolbox.pset, fmt="dot") + "\n")
    fs.write_tree_picture(folder, best, toolbox.pset)
    if best.learned is not None:
        save_state(folder / fs.LEARNED, best.learned)
    stats = dict(best.stats or {})
    env_kwargs = _env_kwargs(config)
    rescored = rescore(
        config.env_id, compile_bt(best, toolbox.pset),
        live_learner(toolbox.settings.learner, config.env_id, best.learned, **env_kwargs),
        seed=rescore_seed(config.seed), default_action=toolbox.pset.bt_spec.default_action,
        **env_kwargs,
    )
    return logbook, {
        "best_fitness": float(best.fitness.values[0]),
        "best_tree": str(best),
        "best_instinct_ratio": float(stats.get("instinct_ratio", 0.0)),
        "best_size": len(best),
        **rescored,
    }


def run_rl(config: RunConfig, folder: Path, resume: bool, progress: Progress,
           trust: bool = False, tensorboard=None):
    """Train ``config``'s learner alone (RL-only) in ``folder``; write its learned state and
    return ``(logbook, best)``."""
    fs.write_json(folder / fs.CONFIG, resolved_config(config))
    # A checkpoint (the learner with its replay buffer) per generation's worth of episodes,
    # not per evaluation: evaluations come every 10 episodes.
    per_checkpoint = max(config.generation_cost // config.eval_every, 1)
    on_eval = progress.on_eval
    board = None
    if tensorboard is not None:
        board = TensorBoardLog(tensorboard)

        def on_eval(point, logbook):
            board(point, None, logbook)
            progress.on_eval(point, logbook)

    try:
        state, logbook = rl_only(
            config.env_id, config.learner, config.budget, config.rewardless, config.seed,
            eval_every=config.eval_every, eval_episodes=config.eval_episodes,
            exploration=PRESETS[config.preset].exploration, checkpoint=folder / fs.CHECKPOINT,
            checkpoint_every=per_checkpoint, resume=resume, trust_checkpoint=trust,
            on_eval=on_eval, stop_when_solved=config.stop_when_solved, **config.toolbox_kwargs,
        )
    finally:
        if board is not None:
            board.close()
    return logbook, rl_final(config, folder, state, logbook)


def rl_final(config: RunConfig, folder: Path, state, logbook) -> dict[str, Any]:
    """An RL-only run's end in ``folder``: keep its learned state, re-score its final policy,
    and return the summary's fields about it (``best``)."""
    save_state(folder / fs.LEARNED, state)
    last = logbook.chapters["fitness"][-1]["max"]
    learner = resolve_learner(config.learner, PRESETS[config.preset].exploration,
                              config.learner_kwargs)
    env_kwargs = _env_kwargs(config)
    rescored = rescore(config.env_id, SilentInstinct(),
                       live_learner(learner, config.env_id, state, **env_kwargs),
                       seed=rescore_seed(config.seed), **env_kwargs)
    return {"best_fitness": float(last), "best_tree": None, "best_instinct_ratio": 0.0,
            "best_size": 0, **rescored}
