"""The Evo-RL loop: fitness with infancy, inheriting variation, ea_evorl, baselines, maps."""

from evorl_deap.bt import PopulationInstinct
from evorl_deap.envs import BATCHED_ENV_IDS
from evorl_deap.evolution.baselines import SilentInstinct, ea_only, rl_only
from evorl_deap.evolution.carry import LearnedStateLost
from evorl_deap.evolution.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from evorl_deap.evolution.dispatch import (
    EvaluationPair,
    evaluate_generation,
    generation_batches,
    map_workers,
)
from evorl_deap.evolution.evaluate import EvaluationError, evaluate, evaluate_population, maturity
from evorl_deap.evolution.life import EvaluationResult, LifeSettings, LiveLearners, lives
from evorl_deap.evolution.loop import INHERITANCE, default_stats, ea_evorl, same_agent
from evorl_deap.evolution.operators import mate, mut_learned, mutate
from evorl_deap.evolution.parallel import ProcessMap, RayMap, WorkerError, make_map
from evorl_deap.evolution.rl_lockstep import rl_only_lockstep
from evorl_deap.evolution.seeding import derive_seed
from evorl_deap.evolution.tensorboard_log import TensorBoardLog
from evorl_deap.evolution.toolbox import (
    PRESETS,
    EvoRLFitness,
    EvoRLIndividual,
    Preset,
    Settings,
    evolve,
    make_toolbox,
)

__all__ = [
    "BATCHED_ENV_IDS",
    "PopulationInstinct",
    "evaluate_population",
    "same_agent",
    "CheckpointError",
    "EvaluationError",
    "EvaluationPair",
    "EvaluationResult",
    "EvoRLFitness",
    "EvoRLIndividual",
    "INHERITANCE",
    "LearnedStateLost",
    "LifeSettings",
    "LiveLearners",
    "PRESETS",
    "Preset",
    "ProcessMap",
    "RayMap",
    "Settings",
    "WorkerError",
    "SilentInstinct",
    "TensorBoardLog",
    "default_stats",
    "derive_seed",
    "ea_evorl",
    "ea_only",
    "evaluate",
    "evaluate_generation",
    "evolve",
    "generation_batches",
    "lives",
    "load_checkpoint",
    "make_map",
    "make_toolbox",
    "map_workers",
    "mate",
    "maturity",
    "mut_learned",
    "mutate",
    "rl_only",
    "rl_only_lockstep",
    "save_checkpoint",
]
