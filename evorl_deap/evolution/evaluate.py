"""One individual's life: infancy (learning where the instinct is silent), then maturity.

``evaluate`` is the fitness function of Evo-RL. It compiles the individual's behaviour tree into
an instinct, builds its learner from the inherited state (or fresh), trains the learner for
``infancy_episodes`` on the rewardless environment, then scores the greedy agent on the true
reward over ``eval_episodes`` episodes run side by side in one batched environment.

DEAP's ``toolbox.map`` returns only what the evaluation returns, so the learned state and the
statistics are also part of an :class:`EvaluationResult` that the loop carries back
(:func:`evaluate_job`); :func:`evaluate` sets them on the individual for direct callers.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from deap import gp

from evorl_deap.bt import compile_bt
from evorl_deap.envs import env_spec, make_env, make_vec_env
from evorl_deap.evolution.carry import FitnessValues
from evorl_deap.evolution.seeding import derive_seed
from evorl_deap.learners import train

__all__ = [
    "EvaluationError", "EvaluationResult", "Newborn", "evaluate", "evaluate_job", "infancy",
    "maturity",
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


@dataclass(frozen=True)
class EvaluationResult:
    """What one evaluation sends back across a process boundary."""

    fitness: tuple[float, ...]
    learned: dict[str, np.ndarray] | None
    stats: dict[str, Any]


class ObservationCheck:
    """Refuses NaN and infinite observations. Works on one observation or a batch.

    Observations outside a finite observation space's bounds are allowed (LunarLander leaves
    them legitimately): the rewardless wrappers warn once and clip them for binning only.
    """

    def __init__(self, space: gym.Space):
        self.box = isinstance(space, gym.spaces.Box)
        self.space = space

    def __call__(self, obs, where: str) -> None:
        if not self.box:
            return
        arr = np.asarray(obs)
        finite = np.isfinite(arr)
        if not finite.all():
            bad = arr if arr.ndim == 1 else arr[~finite.all(axis=1)][0]
            kind = "a NaN" if np.isnan(bad).any() else "an infinite"
            raise ValueError(
                f"the environment returned {kind} observation during {where}: {bad.tolist()} "
                f"(observation space {self.space})"
            )


class CheckedObservations(gym.Wrapper):
    """Raises a clear ValueError on a NaN or infinite observation during infancy.

    Per step only finiteness is checked (one sum, ~2 us); the full check of
    :class:`ObservationCheck` runs on the reset observation and in the batched maturity, where
    it costs little per observation.
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self._check = ObservationCheck(env.observation_space)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._check(obs, "infancy")
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self._check.box and not math.isfinite(float(np.sum(obs))):
            self._check(obs, "infancy")
        return obs, reward, terminated, truncated, info


def maturity(
    instinct,
    learner,
    env_id: str,
    episodes: int,
    seed: int | None,
    default_action: int = 0,
    **env_kwargs,
) -> tuple[np.ndarray, int, int]:
    """Greedy rollouts of ``episodes`` episodes side by side, on the true reward.

    The instinct decides where it claims the state; the (greedy) learner, or
    ``default_action`` when there is none, decides elsewhere. Steps after an episode's end
    (the vector env's autoreset step) are not counted.

    :returns: ``(returns, steps, instinct_steps)``: the per-episode true returns, the env steps
        taken by live episodes, and how many of those the instinct decided.
    """
    venv = make_vec_env(env_id, episodes, rewardless=0.0, seed=seed, **env_kwargs)
    try:
        check = ObservationCheck(venv.single_observation_space)
        obs, _ = venv.reset(seed=seed)
        alive = np.ones(episodes, dtype=bool)
        returns = np.zeros(episodes, dtype=np.float64)
        steps = instinct_steps = 0
        while alive.any():
            check(obs[alive], "maturity")
            actions, claimed = instinct.batch(obs)
            silent = ~claimed & alive
            if silent.any():
                if learner is None:
                    actions[silent] = default_action
                else:
                    actions[silent] = learner.act_batch(obs[silent])
            actions[~alive] = default_action
            steps += int(alive.sum())
            instinct_steps += int((claimed & alive).sum())
            obs, reward, terminated, truncated, info = venv.step(actions)
            true_reward = info.get("true_reward", reward) if isinstance(info, dict) else reward
            returns += np.where(alive, true_reward, 0.0)
            alive &= ~(np.asarray(terminated) | np.asarray(truncated))
        return returns, steps, instinct_steps
    finally:
        venv.close()


def infancy(instinct, learned, learner, env_id: str, episodes: int, *, rewardless: float,
            infancy_seed: int | None, learner_seed: int | None, mask_seed, bins=None,
            ranges=None, env_kwargs=None):
    """Train a learner, fresh or from ``learned``, for ``episodes`` episodes on the rewardless
    env, acting where the instinct is silent. The env is seeded once, by the first reset, and
    its stream continues from episode to episode.

    :returns: ``(live learner, list of EpisodeStats)``.
    """
    env = make_env(env_id, rewardless, seed=infancy_seed, mask_seed=mask_seed, bins=bins,
                   ranges=ranges, **(env_kwargs or {}))
    binning = env.binning
    env = CheckedObservations(env)
    try:
        live = learner.build(env.observation_space, env.action_space, seed=learner_seed,
                             binning=binning, env_id=env_id)
        if learned is not None:
            live.set_state(learned)
        return live, train(env, live, episodes, instinct, seed=infancy_seed)
    finally:
        env.close()


def _reward_threshold(env_id: str) -> float | None:
    threshold = env_spec(env_id).reward_threshold
    return None if threshold is None else float(threshold)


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
    if seed is None:
        seed = random.getrandbits(63)
    result = _evaluate(
        individual, getattr(individual, "learned", None), pset, env_id, learner, rewardless,
        infancy_episodes, eval_episodes, seed, mask_seed, bins, ranges, default_action,
        env_kwargs=env_kwargs,
    )
    individual.learned = result.learned
    individual.stats = result.stats
    return FitnessValues(result.fitness)


def _evaluate(
    tree, learned, pset, env_id, learner, rewardless, infancy_episodes, eval_episodes, seed,
    mask_seed, bins, ranges, default_action, *, env_kwargs=None,
) -> EvaluationResult:
    if infancy_episodes < 0 or int(infancy_episodes) != infancy_episodes:
        raise ValueError(f"infancy_episodes must be an integer >= 0; got {infancy_episodes!r}")
    if eval_episodes < 1 or int(eval_episodes) != eval_episodes:
        raise ValueError(f"eval_episodes must be an integer >= 1; got {eval_episodes!r}")
    if not 0.0 <= rewardless <= 1.0:
        raise ValueError(f"rewardless must be in [0, 1]; got {rewardless!r}")
    instinct = compile_bt(tree, pset)
    if default_action is None:
        default_action = pset.bt_spec.default_action
    mask_seed = 0 if mask_seed is None else mask_seed
    base = 0 if seed is None else seed
    infancy_seed, learner_seed, maturity_seed = (derive_seed(base, k) for k in range(3))
    make_kwargs = {"bins": bins, "ranges": ranges}

    live = None
    infancy_returns: list[float] = []
    train_steps = 0
    train_instinct_steps = 0
    if learner is not None:
        live, episodes = infancy(instinct, learned, learner, env_id, infancy_episodes,
                                 rewardless=rewardless, infancy_seed=infancy_seed,
                                 learner_seed=learner_seed, mask_seed=mask_seed,
                                 env_kwargs=env_kwargs, **make_kwargs)
        infancy_returns = [e.true_return for e in episodes]
        train_steps = sum(e.steps for e in episodes)
        train_instinct_steps = sum(e.instinct_steps for e in episodes)

    returns, eval_steps, instinct_steps = maturity(
        instinct, live, env_id, eval_episodes, maturity_seed, default_action,
        **make_kwargs, **(env_kwargs or {}),
    )
    fitness = float(returns.mean())
    threshold = _reward_threshold(env_id)
    stats = {
        "fitness": fitness,
        "instinct_ratio": instinct_steps / eval_steps if eval_steps else 0.0,
        "train_episodes": int(infancy_episodes) if learner is not None else 1,
        "train_steps": int(train_steps),
        "train_instinct_ratio": train_instinct_steps / train_steps if train_steps else 0.0,
        "infancy_return": float(np.mean(infancy_returns)) if infancy_returns else float("nan"),
        "eval_episodes": int(eval_episodes),
        "eval_steps": int(eval_steps),
        "solved": bool(threshold is not None and fitness >= threshold),
        "size": len(tree),
    }
    if hasattr(live, "grad_steps"):
        stats["grad_steps"] = int(live.grad_steps)
        stats["learner_transitions"] = int(live.transitions)
    return EvaluationResult((fitness,), None if live is None else live.get_state(), stats)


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
