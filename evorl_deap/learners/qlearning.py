"""Tabular Q-learning over binned observations, the paper's Q-learner.

The table has one row per cell of a :class:`~evorl_deap.envs.binning.Binning`; by default the
cells are the environment's rewardless bins (same bins and ranges), the paper's setup and the
only pairing that reproduced its RL-only deterioration (see docs/design.rst). The update is the
semi-MDP one-step rule ``q[s, a] += lr * (r + discount * max(q[s']) - q[s, a])`` (no bootstrap
after a termination). This module holds the config; the algorithm is
:class:`~evorl_deap.learners.StackedQ`, many tables stacked into one array.

Under ``rewardless="skip"`` (default) a transition without feedback changes nothing, so a
move into a rewardless cell keeps ``q_init``: with CartPole's +1 rewards that is below a real
failure's target (1.0), and the learner learns to avoid such holes. The initial
value therefore matters and is the config field ``q_init``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from evorl_deap.envs.binning import Binning, make_binning
from evorl_deap.learners.base import (
    SCHEDULES,
    LearnerConfig,
    check_epsilon,
    check_int,
    discrete_actions,
)

__all__ = ["MAX_TABLE_ENTRIES", "QLearner", "check_table_size"]

#: Default limit on a Q-table's entries (cells x actions): 2,000,000 entries are 32 MB with
#: the visit counts, per individual. Raise ``QLearner(max_table_entries=...)`` deliberately.
MAX_TABLE_ENTRIES = 2_000_000


def check_table_size(binning: Binning, n_actions: int, limit: int = MAX_TABLE_ENTRIES) -> None:
    """Refuse, before allocating it, a Q-table of more than ``limit`` entries.

    :raises ValueError: naming the size, ``bins=`` and the network learners.
    """
    entries = binning.n_bins * int(n_actions)
    if entries <= limit:
        return
    ndim = binning.ndim
    fit = 2
    while (fit + 1) ** ndim * n_actions <= limit:
        fit += 1
    hint = (f"bins={fit} gives {fit ** ndim:,} cells" if fit ** ndim * n_actions <= limit
            else "no uniform bins= fits")
    raise ValueError(
        f"a Q-table over {binning.n_bins:,} cells (bins {list(binning.counts)}) x {n_actions} "
        f"actions = {entries:,} entries ({entries * 16 / 1e9:.2f} GB with visit counts) exceeds "
        f"max_table_entries={limit:,}; pass fewer bins= ({hint}), use DQN or PPO "
        f"(learner='dqn' or 'ppo'), or raise QLearner(max_table_entries=...)"
    )


@dataclass(frozen=True)
class QLearner(LearnerConfig):
    """Configuration of a tabular Q-learner (build a live one with :meth:`build`).

    The default explores by lineage age (ours, measured); a constant epsilon is
    ``QLearner(epsilon_schedule="constant", epsilon=0.1)`` (the ``paper`` preset's schedule;
    the value 0.1 is ours: the paper states no epsilon).
    """

    MERGES = ("mean", "visits")
    LEARNABLE = ("q",)

    #: Step size of the tabular update.
    learning_rate: float = 0.2
    #: Initial value of every Q entry (see the module docstring for why it matters).
    q_init: float = 0.0
    #: ``"age"``: epsilon decays linearly with the lineage age; ``"constant"``: fixed.
    epsilon_schedule: str = "age"
    #: Epsilon of the ``"constant"`` schedule.
    epsilon: float = 0.1
    #: Epsilon at age 0 under the ``"age"`` schedule.
    epsilon_start: float = 1.0
    #: Epsilon from age ``epsilon_decay_episodes`` on under the ``"age"`` schedule.
    epsilon_end: float = 0.05
    #: Episodes of lineage age over which epsilon decays (200-500 worked in our runs).
    epsilon_decay_episodes: float = 400.0
    #: Bins per dimension of the table's own cells (``None``: the environment's binning).
    bins: int | tuple[int, ...] | None = None
    #: ``(low, high)`` per dimension of the table's own cells (``None``: the env's ranges).
    ranges: tuple[tuple[float, float] | None, ...] | None = None
    #: Default standard deviation of :meth:`perturb`'s noise, in reward units.
    perturb_sigma: float = 1.0
    #: Largest Q-table (cells x actions) :meth:`build` allocates; larger raises ValueError.
    max_table_entries: int = MAX_TABLE_ENTRIES

    def __post_init__(self) -> None:
        super().__post_init__()
        check_int("max_table_entries", self.max_table_entries, 1)
        if self.learning_rate > 1:
            raise ValueError(f"learning_rate must be in (0, 1]; got {self.learning_rate!r}")
        if not np.isfinite(self.q_init):
            raise ValueError(f"q_init must be finite; got {self.q_init!r}")
        check_epsilon(self, SCHEDULES)

    def cells(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        *,
        binning: Binning | None = None,
        env_id: str | None = None,
    ) -> tuple[Binning, int]:
        """The table's cells and number of actions for these spaces.

        :param binning: the environment's (rewardless) binning; the cells default to it, and
            ``bins`` / ``ranges`` override its counts / ranges.
        :param env_id: used for the documented default bins and ranges when ``binning`` is None.
        :raises ValueError: if the table would exceed ``max_table_entries``.
        """
        n_actions = discrete_actions(action_space, "QLearner")
        if binning is not None and not isinstance(binning, Binning):
            raise TypeError(f"binning must be a Binning or None; got {type(binning).__name__}")
        if binning is None or self.bins is not None or self.ranges is not None:
            if binning is not None and self.ranges is None and not binning.discrete:
                ranges = tuple(zip(binning.low, binning.high))
            else:
                ranges = self.ranges
            bins = self.bins
            if bins is None and binning is not None:
                bins = binning.counts
            binning = make_binning(observation_space, bins=bins, ranges=ranges, env_id=env_id)
        check_table_size(binning, n_actions, self.max_table_entries)
        return binning, n_actions

    def stack_type(self) -> type:
        """The algorithm: :class:`~evorl_deap.learners.StackedQ` (its ``build`` takes the
        ``binning`` and ``env_id`` of :meth:`cells`)."""
        from evorl_deap.learners.batched_q import StackedQ

        return StackedQ

    def average(self, states: Sequence[Mapping[str, np.ndarray]], merge: str = "mean") -> dict:
        """Merge parents' states into a child's (the mate).

        ``"mean"``: element-wise mean of ``q``, ``visits`` and ``age`` (the paper's).
        ``"visits"`` (ours): ``q = sum_i v_i q_i / sum_i v_i`` per entry, ``q_init`` where no
        parent visited it, so an entry one parent never updated does not halve what the other
        learned; ``visits`` and ``age`` are still the mean, so the child's counts stay on the
        parents' scale rather than growing with every generation.
        """
        out = super().average(states, merge)
        if merge == "visits":
            v = np.stack([np.asarray(s["visits"], dtype=np.float64) for s in states])
            q = np.stack([np.asarray(s["q"], dtype=np.float64) for s in states])
            total = v.sum(axis=0)
            weighted = (v * q).sum(axis=0)
            out["q"] = np.where(
                total > 0, weighted / np.where(total > 0, total, 1.0), self.q_init
            )
        return out
