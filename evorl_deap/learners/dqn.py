"""Deep Q-learning (DQN): an MLP Q-network, a replay buffer, a target network, Huber loss, Adam.

Training follows the semi-MDP protocol: each stored transition keeps its own discount
(``gamma**k``), and the target is ``r + discount * max_a Q_target(s', a)`` unless terminated.
The counters ``train_freq``, ``gradient_steps``, ``learning_starts`` and
``target_update_interval`` count the learner's own transitions (``observe`` calls), like
Stable-Baselines3 counts env steps, so the rl-zoo settings can be passed unchanged.

The one idea: an Evo-RL infancy is short (10 episodes, about 100 to 2,000 learner
transitions, fewer where rewardless transitions are skipped), and a lineage lives for many
infancies. So the defaults learn from the first stored transition (a minibatch is at most the
transitions stored), take several gradient steps per transition, refresh the target network
several times per infancy, and a child inherits more than its parents' online weights: their
averaged Adam moments, the most recent part of their replay buffers (merged from both
parents, bounded), and optionally the target network. Everything inherited is part of the
learned state: a flat dict of arrays that the mate merges, the mutation perturbs (the online
weights only), and ``save_state`` writes. ``docs/rl-settings.rst`` gives each setting's
reason and measurements.

This module holds the config; the algorithm is :class:`~evorl_deap.learners.StackedDQN`.
"""

from __future__ import annotations

from dataclasses import dataclass

from evorl_deap.learners.base import (
    LearnerConfig,
    check_bool,
    check_choice,
    check_epsilon,
    check_int,
    check_network,
)

__all__ = ["DQNLearner"]

DQN_SCHEDULES = ("constant", "age", "steps")
#: The initial weights ``weight_init`` names (see ``make_mlp``).
INITS = ("orthogonal", "uniform")


@dataclass(frozen=True)
class DQNLearner(LearnerConfig):
    """Configuration of a DQN learner (build a live one with :meth:`build`).

    The defaults fit an Evo-RL infancy (see the module docstring): gradient steps from the
    first stored transition on (minibatches of ``min(batch_size, stored)``), ``gradient_steps``
    per transition, a target copy every ``target_update_interval`` transitions, and a child
    that inherits its parents' averaged weights and Adam moments and the newest
    ``inherit_buffer`` transitions of their replay buffers (the target network can be
    inherited too: ``inherit_target``). The rl-zoo CartPole-v1 settings are
    ``DQNLearner(learning_rate=2.3e-3, hidden=(256, 256), buffer_size=100_000,
    learning_starts=1000, target_update_interval=10, train_freq=256, gradient_steps=128,
    epsilon_schedule="steps", epsilon_end=0.04, epsilon_decay_steps=8000, inherit_buffer=0,
    inherit_optimizer=False)``.
    """

    LEARNABLE = ("q_net.",)

    #: Hidden layer sizes of the Q-network (ReLU).
    hidden: tuple[int, ...] = (64, 64)
    #: ``"orthogonal"``: orthogonal weights, gain sqrt(2), zero biases; ``"uniform"``:
    #: PyTorch's ``nn.Linear`` initialisation (SB3's and CleanRL's DQN). Orthogonal learned
    #: faster in short infancies; with the zoo's long runs the two were within seed noise
    #: (``benchmarks/rl_only.py`` uses "uniform").
    weight_init: str = "orthogonal"
    #: Transitions per gradient step; while fewer are stored, the minibatch is all of them
    #: (sampled with replacement, as always).
    batch_size: int = 32
    #: Replay buffer capacity (transitions; FIFO).
    buffer_size: int = 50_000
    #: Transitions seen before the first gradient step (0: from the first stored one).
    learning_starts: int = 0
    #: Train every this many transitions.
    train_freq: int = 1
    #: Gradient steps each time training runs.
    gradient_steps: int = 4
    #: Copy the online weights to the target network every this many transitions.
    target_update_interval: int = 20
    #: Gradient-norm clip.
    max_grad_norm: float = 10.0
    #: ``"age"``: epsilon decays with lineage age (episodes); ``"steps"``: with this learner's
    #: own transitions (SB3's exploration_fraction * total steps; not inherited);
    #: ``"constant"``: fixed ``epsilon``.
    epsilon_schedule: str = "age"
    #: Epsilon of the ``"constant"`` schedule (ours; the paper states no epsilon).
    epsilon: float = 0.1
    #: Epsilon at the schedule's start.
    epsilon_start: float = 1.0
    #: Epsilon at and after the schedule's end.
    epsilon_end: float = 0.05
    #: Episodes of lineage age over which epsilon decays (``"age"``).
    epsilon_decay_episodes: float = 100.0
    #: Transitions over which epsilon decays (``"steps"``).
    epsilon_decay_steps: int = 10_000
    #: ``"auto"``: one-hot for a Discrete observation space, flattened for a Box;
    #: ``"one_hot"`` requires a Discrete space, ``"none"`` a Box.
    obs_encoding: str = "auto"
    #: torch intra-op threads, set at build (two workers on two cores must not fight).
    num_threads: int = 1
    #: The most recent stored transitions a child inherits (bounded by ``buffer_size``; the
    #: mate interleaves both parents' newest transitions up to this bound); 0: a fresh buffer
    #: every infancy.
    inherit_buffer: int = 2_000
    #: Inherit the target network's weights (else it starts as a copy of the online network).
    inherit_target: bool = False
    #: Inherit Adam's first and second moments and step count (else a fresh optimizer).
    inherit_optimizer: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        check_epsilon(self, DQN_SCHEDULES)
        check_choice("weight_init", self.weight_init, INITS)
        check_network(self)
        for name in ("batch_size", "buffer_size", "train_freq", "gradient_steps",
                     "target_update_interval"):
            check_int(name, getattr(self, name), 1)
        for name in ("learning_starts", "epsilon_decay_steps", "inherit_buffer"):
            check_int(name, getattr(self, name), 0)
        check_bool("inherit_target", self.inherit_target)

    @property
    def inherited_replay(self) -> int:
        """How many transitions a learned state carries at most."""
        return min(self.inherit_buffer, self.buffer_size)

    def stack_type(self) -> type:
        """The algorithm: :class:`~evorl_deap.learners.StackedDQN`."""
        from evorl_deap.learners.batched_nets import StackedDQN

        return StackedDQN
