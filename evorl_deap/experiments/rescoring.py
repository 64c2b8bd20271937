"""A run's final agent re-scored on fresh episodes: the final value that no selection chose.

The paper's final value is the best fitness of the last generation: for Evo-RL and EA-only the
largest of 30 noisy 100-episode means, each of an agent that selection then favoured, against
RL-only's one policy scored once. The maximum of noisy scores is biased upward, so the tables
add a **re-scored** value per run: its final best agent (the hall of fame's best for Evo-RL and
EA-only, the final policy for RL-only) played greedily on the true reward for
:data:`RESCORE_EPISODES` episodes whose seeds no training, evaluation or selection used.

The one idea is the seed stream. Every seed of a run comes from
:func:`~evorl_deap.evolution.seeding.derive_seed` with at most four 32-bit words of input (the
run seed, a generation and an index; or a derived 63-bit seed, two words, and a stream index).
:func:`rescore_seed` instead spawns a child of the run seed
(``np.random.SeedSequence(run_seed, spawn_key=(RESCORE_KEY,))``): numpy pads the entropy to its
four-word pool before it appends a spawn key, so the child's input is five words long with a
non-zero fifth, an input none of the run's ``derive_seed`` calls gives.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from evorl_deap.envs import make_env
from evorl_deap.evolution.evaluate import maturity

__all__ = ["RESCORE_EPISODES", "RESCORE_KEY", "live_learner", "rescore", "rescore_seed"]

#: Greedy episodes of the re-scoring (the paper's 100 maturity episodes).
RESCORE_EPISODES = 100
#: The spawn key of the re-scoring stream (any constant; it names the stream).
RESCORE_KEY = 1


def rescore_seed(run_seed: int) -> int:
    """The maturity seed of a run's re-scoring: a 63-bit seed from a stream of its own.

    :param run_seed: the run's seed (a non-negative integer).
    """
    if isinstance(run_seed, bool) or not isinstance(run_seed, (int, np.integer)) \
            or run_seed < 0:
        raise ValueError(f"run_seed must be a non-negative integer; got {run_seed!r}")
    seq = np.random.SeedSequence(int(run_seed), spawn_key=(RESCORE_KEY,))
    state = seq.generate_state(2, dtype=np.uint32)
    return int((int(state[0]) << 31) ^ int(state[1]))


def live_learner(config, env_id: str, state: dict[str, np.ndarray] | None, **env_kwargs):
    """A live learner of ``config`` holding ``state`` (``None`` if either is ``None``), built
    on ``make_env(env_id, **env_kwargs)`` (the run's ``bins`` and gym keyword arguments)."""
    if config is None or state is None:
        return None
    env = make_env(env_id, **env_kwargs)
    try:
        live = config.build(env.observation_space, env.action_space, seed=0,
                            binning=env.binning, env_id=env_id)
    finally:
        env.close()
    live.set_state(state)
    return live


def rescore(env_id: str, instinct, learner, *, seed: int, episodes: int = RESCORE_EPISODES,
            default_action: int = 0, **env_kwargs) -> dict[str, Any]:
    """Play one agent greedily for ``episodes`` episodes on the true reward (the batched
    maturity), from the maturity seed ``seed`` (see :func:`rescore_seed`).

    :param instinct: the compiled instinct (RL-only: one that never claims a state).
    :param learner: the live learner, or ``None`` (EA-only: silent ticks take
        ``default_action``).
    :returns: the summary fields ``final_rescored`` (mean return), ``final_rescored_sem``
        (its standard error over the episodes), ``rescore_episodes`` and ``rescore_seed``.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) \
            or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1; got {episodes!r}")
    returns, _, _ = maturity(instinct, learner, env_id, int(episodes), seed, default_action,
                             **env_kwargs)
    spread = returns.std(ddof=1) / np.sqrt(returns.size) if returns.size > 1 else 0.0
    return {
        "final_rescored": float(returns.mean()),
        "final_rescored_sem": float(spread),
        "rescore_episodes": int(episodes),
        "rescore_seed": int(seed),
    }
