"""The instinct boundary: run episodes where the instinct acts first and the learner fills in.

At each step the instinct (any object with ``__call__(obs) -> int | None``) is asked first;
only where it is silent (``None``) does the learner act, and the learner learns only from the
states it acted in. From the learner's view the instinct is part of the environment, so one
learner transition runs from a state where it acted to the next state where it acts again (or
the episode's end): its reward is ``r_0 + gamma r_1 + ... + gamma**(k-1) r_(k-1)`` over the
``k`` env steps spanned and its discount is ``gamma**k``. This is the semi-MDP (options)
view: the instinct's steps are one temporally extended outcome of the learner's action, so
bootstrapping from the next decision state with ``gamma**k`` keeps the values the learner
estimates on the same scale as plain per-step returns. A transition is without feedback if any
of its steps landed in a rewardless state (``info["rewardless"]``); the learner's
``rewardless`` option decides what happens to it. Fitness-relevant returns use
``info["true_reward"]`` (absent: the env's reward).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["EpisodeStats", "run_episode", "train"]


@dataclass(frozen=True)
class EpisodeStats:
    """What one episode did."""

    #: Sum of ``info["true_reward"]`` (the env's reward where absent).
    true_return: float
    #: Sum of the rewards the environment gave (0.0 in rewardless states).
    reward_return: float
    #: Env steps taken.
    steps: int
    #: Steps decided by the instinct.
    instinct_steps: int
    #: Steps decided by the learner (or by ``default_action`` when there is no learner).
    learner_steps: int
    #: Steps that landed in a rewardless state.
    rewardless_steps: int


def run_episode(
    env: Any,
    learner: Any = None,
    instinct: Any = None,
    *,
    explore: bool = True,
    learn: bool = True,
    default_action: int = 0,
    seed: int | None = None,
) -> EpisodeStats:
    """Run one episode of ``env`` with the instinct first and the learner where it is silent.

    :param env: a gymnasium environment with a ``Discrete`` action space.
    :param learner: a live learner (``config.build(...)``), or ``None`` for EA-only mode,
        where silent steps take ``default_action``.
    :param instinct: ``instinct(obs) -> int | None``, or ``None`` (always silent: RL-only).
    :param explore: the learner explores (infancy) or acts greedily (maturity).
    :param learn: feed transitions to the learner and call ``end_episode`` at the end.
    :param default_action: the action of silent steps without a learner.
    :param seed: passed to ``env.reset``.
    """
    if isinstance(default_action, bool) or not isinstance(default_action, (int, np.integer)):
        raise TypeError(f"default_action must be an int; got {default_action!r}")
    if learner is None:
        learn = False
        gamma = 1.0
    else:
        gamma = float(learner.config.gamma)
        act = learner.act
        observe = learner.observe
    obs, _ = env.reset(seed=seed)
    step = env.step
    true_return = reward_return = 0.0
    steps = instinct_steps = learner_steps = rewardless_steps = 0
    pending = False
    p_obs = None
    p_action = 0
    acc = 0.0
    disc = 1.0
    feedback = True
    while True:
        decision = None if instinct is None else instinct(obs)
        if decision is None:
            learner_steps += 1
            if learner is None:
                action = default_action
            else:
                if pending and learn:
                    observe(p_obs, p_action, acc, obs, disc, False, feedback)
                action = act(obs, explore)
                pending = True
                p_obs, p_action = obs, action
                acc, disc, feedback = 0.0, 1.0, True
        else:
            instinct_steps += 1
            action = decision
        obs, reward, terminated, truncated, info = step(action)
        steps += 1
        reward = float(reward)
        reward_return += reward
        rewardless = info.get("rewardless", False)
        if rewardless:
            rewardless_steps += 1
            feedback = False
        true_return += float(info.get("true_reward", reward))
        if pending:
            acc += disc * reward
            disc *= gamma
        if terminated or truncated:
            break
    if learn:
        if pending:
            observe(p_obs, p_action, acc, obs, disc, bool(terminated), feedback)
        learner.end_episode()
    return EpisodeStats(
        true_return, reward_return, steps, instinct_steps, learner_steps, rewardless_steps
    )


def train(
    env: Any, learner: Any, episodes: int, instinct: Any = None, *, seed: int | None = None
) -> list[EpisodeStats]:
    """Train ``learner`` for ``episodes`` exploring episodes, then call ``learner.finish()``.

    :param seed: seeds the first ``env.reset``; later episodes continue the env's own stream.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 0:
        raise ValueError(f"episodes must be an int >= 0; got {episodes!r}")
    if learner is None:
        raise ValueError("learner must be a live learner for train(); use run_episode for EA-only")
    out = []
    for i in range(int(episodes)):
        out.append(run_episode(env, learner, instinct, seed=seed if i == 0 else None))
    learner.finish()
    return out
