"""evorl-deap: Evo-RL for DEAP.

Behaviour trees evolved by genetic programming are an agent's *instinct*; a reinforcement
learner trained during each fitness evaluation (the agent's *infancy*) decides wherever the
instinct is silent, and children inherit the average of their parents' learned weights.
"""

__version__ = "0.1.0.dev0"

__all__ = ["__version__"]
