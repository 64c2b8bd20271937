"""``python -m evorl_deap``: the ``evorl-deap`` command."""

from evorl_deap.cli import entry

if __name__ == "__main__":
    entry()
