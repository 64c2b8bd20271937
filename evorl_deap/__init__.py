"""evorl-deap: Evo-RL for DEAP.

Behaviour trees evolved by genetic programming are an agent's *instinct*; a reinforcement
learner trained during each fitness evaluation (the agent's *infancy*) decides wherever the
instinct is silent, and children inherit the average of their parents' learned weights.

The names below are the public surface; subpackages hold the rest: ``evorl_deap.bt``
(behaviour trees), ``evorl_deap.envs`` (rewardless and batched environments),
``evorl_deap.learners``, ``evorl_deap.evolution``, ``evorl_deap.algorithms`` (DEAP's
algorithms with Evo-RL's guarantees) and ``evorl_deap.experiments`` (run folders, reports,
saved agents).
"""

#: The package version.
__version__ = "0.1.0.dev0"

from evorl_deap import algorithms  # noqa: E402
from evorl_deap.bt import (  # noqa: E402
    BTSpec,
    Instinct,
    Status,
    compile_bt,
    count_dead,
    cx_bt,
    gen_bt,
    make_pset,
    mut_bt,
    parse_bt,
    render,
)
from evorl_deap.envs import (  # noqa: E402
    RewardlessStates,
    RewardlessVectorEnv,
    make_env,
    make_vec_env,
    plot_rewardless_mask,
)
from evorl_deap.evolution import (  # noqa: E402
    PRESETS,
    CheckpointError,
    EvaluationError,
    default_stats,
    ea_evorl,
    ea_only,
    evaluate,
    evaluate_population,
    evolve,
    make_toolbox,
    mate,
    mut_learned,
    mutate,
    rl_only,
    rl_only_lockstep,
    same_agent,
)
from evorl_deap.learners import (  # noqa: E402
    DQNLearner,
    EpisodeStats,
    Learner,
    PPOLearner,
    QLearner,
    load_state,
    run_episode,
    save_state,
    train,
)

__all__ = [
    "BTSpec",
    "CheckpointError",
    "DQNLearner",
    "EpisodeStats",
    "EvaluationError",
    "Instinct",
    "Learner",
    "PPOLearner",
    "PRESETS",
    "QLearner",
    "RewardlessStates",
    "RewardlessVectorEnv",
    "Status",
    "__version__",
    "algorithms",
    "compile_bt",
    "count_dead",
    "cx_bt",
    "default_stats",
    "ea_evorl",
    "ea_only",
    "evaluate",
    "evaluate_population",
    "evolve",
    "same_agent",
    "gen_bt",
    "load_state",
    "make_env",
    "make_pset",
    "make_toolbox",
    "make_vec_env",
    "mate",
    "mut_bt",
    "mut_learned",
    "mutate",
    "parse_bt",
    "plot_rewardless_mask",
    "render",
    "rl_only",
    "rl_only_lockstep",
    "run_episode",
    "save_state",
    "train",
]
