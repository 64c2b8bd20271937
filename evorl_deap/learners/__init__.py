"""Learners that learn only where the instinct is silent: tabular Q, DQN, PPO.

Configs (``QLearner``, ``DQNLearner``, ``PPOLearner``) are small frozen, picklable dataclasses;
each algorithm is written once, as a stack of many learners (``StackedQ``, ``StackedDQN``,
``StackedPPO``) that a population-batched infancy trains together, and
``config.build(observation_space, action_space, seed=...)`` makes a stack of one seen through
:class:`StackMember`, the live learner of the :class:`Learner` protocol. ``run_episode`` /
``train`` are the instinct boundary.

The network stacks (``StackedDQN``, ``StackedPPO``) are imported from their modules on first
use, so a process that trains no network (tabular Q, EA-only, the CLI's help) never loads
PyTorch.
"""

from importlib import import_module
from typing import TYPE_CHECKING

from evorl_deap.learners.base import LearnerConfig
from evorl_deap.learners.batched_q import MemberStream, MemberUniforms, StackedQ
from evorl_deap.learners.dqn import DQNLearner
from evorl_deap.learners.member import Learner, StackMember
from evorl_deap.learners.ppo import PPOLearner
from evorl_deap.learners.qlearning import QLearner
from evorl_deap.learners.runner import EpisodeStats, run_episode, train
from evorl_deap.learners.schedule import linear_by_age
from evorl_deap.learners.state import (
    average_states,
    check_state,
    load_state,
    perturb_state,
    save_state,
)

__all__ = [
    "DQNLearner",
    "EpisodeStats",
    "Learner",
    "LearnerConfig",
    "MemberStream",
    "MemberUniforms",
    "PPOLearner",
    "QLearner",
    "StackedDQN",
    "StackedPPO",
    "StackedQ",
    "StackMember",
    "average_states",
    "linear_by_age",
    "check_state",
    "load_state",
    "perturb_state",
    "run_episode",
    "save_state",
    "train",
]

if TYPE_CHECKING:
    from evorl_deap.learners.batched_nets import StackedDQN
    from evorl_deap.learners.batched_ppo import StackedPPO

#: The names whose modules import PyTorch, and those modules.
_TORCH_BACKED = {
    "StackedDQN": "evorl_deap.learners.batched_nets",
    "StackedPPO": "evorl_deap.learners.batched_ppo",
}


def __getattr__(name: str):
    module = _TORCH_BACKED.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(module), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_TORCH_BACKED))
