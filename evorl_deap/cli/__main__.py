"""``python -m evorl_deap.cli``: the ``evorl-deap`` command, as ``python -m evorl_deap``."""

from evorl_deap.cli import entry

if __name__ == "__main__":
    entry()
