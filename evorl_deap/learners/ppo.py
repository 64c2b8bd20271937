"""Proximal Policy Optimization: separate actor and critic MLPs, GAE, clipped objective.

Transitions are collected until ``n_steps`` are stored, then the networks train for
``n_epochs`` over shuffled minibatches; ``finish`` trains on whatever remains at
the end of an infancy. Each semi-MDP transition keeps its discount ``d = gamma**k``:
``delta = r + d * V(s') - V(s)`` (no ``V(s')`` after a termination) and
``A_t = delta_t + d_t * gae_lambda * A_{t+1}`` along an unbroken chain of transitions, so
lambda weighs per decision of the learner, not per env step. A chain breaks at an episode's
end and where a transition without feedback was skipped. Old log-probabilities and values are
recomputed at the start of an update: the policy does not change while a rollout is collected.

The lineage age can drive the entropy bonus (``entropy_schedule="age"``: from
``ent_coef_start`` to ``ent_coef_end`` over ``ent_decay_episodes``); by default the entropy
coefficient is the constant ``ent_coef`` (the rl-zoo CartPole value 0.0) and the age is only
carried along.

In Evo-RL an infancy is 10 episodes, about 100 to 2,000 learner transitions. A rollout of
``n_steps`` fits several times into a long infancy, and a short one still trains: the final
partial rollout is used by ``finish`` (minibatches are at most the rollout), so
every infancy with two or more stored transitions takes at least ``n_epochs`` gradient steps.
The learned state is both networks' weights and the age, and with ``inherit_optimizer`` Adam's
moments and step count (averaged by the mate like the weights; never perturbed). PPO is
on-policy, so no transitions are inherited. ``docs/rl-settings.rst`` gives each setting's
reason and measurements.

This module holds the config; the algorithm is :class:`~evorl_deap.learners.StackedPPO`.
"""

from __future__ import annotations

from dataclasses import dataclass

from evorl_deap.learners.base import (
    SCHEDULES,
    LearnerConfig,
    check_choice,
    check_int,
    check_network,
    check_positive,
    check_unit,
)

__all__ = ["PPOLearner"]


@dataclass(frozen=True)
class PPOLearner(LearnerConfig):
    """Configuration of a PPO learner (build a live one with :meth:`build`).

    The defaults are the rl-zoo CartPole-v1 settings except the rollout: 128 transitions,
    minibatches of 64 and 10 epochs (the zoo: 8 envs x 32 steps = 256, one minibatch, 20
    epochs), so that an infancy holds several updates (see the module docstring). The zoo's
    settings are ``PPOLearner(n_steps=256, batch_size=256, n_epochs=20)``, and its linear decay
    of the learning rate and clip range over 1e5 steps ``anneal_steps=100_000``.
    ``grad_steps`` counts a live learner's gradient steps.
    """

    #: PPO learns on-policy: no transitions are inherited (``inherited_replay`` is 0).
    LEARNABLE = ("actor.", "critic.")

    #: Discount per environment step.
    gamma: float = 0.98
    #: GAE lambda (per learner decision).
    gae_lambda: float = 0.8
    #: Hidden layer sizes of both actor and critic (tanh).
    hidden: tuple[int, ...] = (64, 64)
    #: Transitions per rollout (an update runs when this many are stored).
    n_steps: int = 128
    #: Minibatch size (at most the rollout).
    batch_size: int = 64
    #: Passes over each rollout.
    n_epochs: int = 10
    #: PPO clip range (initial value if annealed).
    clip_range: float = 0.2
    #: Weight of the value loss.
    vf_coef: float = 0.5
    #: Gradient-norm clip.
    max_grad_norm: float = 0.5
    #: Normalise advantages per minibatch.
    normalize_advantage: bool = True
    #: If set, learning rate and clip range decay linearly to 0 over this many transitions of
    #: the learner's own (SB3's ``linear`` schedules); ``None``: constant.
    anneal_steps: int | None = None
    #: ``"constant"``: entropy coefficient ``ent_coef``; ``"age"``: decays with lineage age.
    entropy_schedule: str = "constant"
    #: Entropy coefficient of the ``"constant"`` schedule.
    ent_coef: float = 0.0
    #: Entropy coefficient at age 0 under ``"age"``.
    ent_coef_start: float = 0.01
    #: Entropy coefficient from age ``ent_decay_episodes`` on under ``"age"``.
    ent_coef_end: float = 0.0
    #: Episodes of lineage age over which the entropy coefficient decays.
    ent_decay_episodes: float = 300.0
    #: ``"auto"``: one-hot for a Discrete observation space, flattened for a Box;
    #: ``"one_hot"`` requires a Discrete space, ``"none"`` a Box.
    obs_encoding: str = "auto"
    #: torch intra-op threads, set at build (two workers on two cores must not fight).
    num_threads: int = 1
    #: Inherit Adam's first and second moments and step count (else a fresh optimizer).
    inherit_optimizer: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        check_unit("gae_lambda", self.gae_lambda)
        check_positive("clip_range", self.clip_range)
        check_positive("vf_coef", self.vf_coef, allow_zero=True)
        check_choice("entropy_schedule", self.entropy_schedule, SCHEDULES)
        for name in ("ent_coef", "ent_coef_start", "ent_coef_end", "ent_decay_episodes"):
            check_positive(name, getattr(self, name), allow_zero=True)
        for name in ("n_steps", "batch_size", "n_epochs"):
            check_int(name, getattr(self, name), 1)
        if self.anneal_steps is not None:
            check_int("anneal_steps", self.anneal_steps, 1)
        check_network(self)

    def stack_type(self) -> type:
        """The algorithm: :class:`~evorl_deap.learners.StackedPPO`."""
        from evorl_deap.learners.batched_ppo import StackedPPO

        return StackedPPO
