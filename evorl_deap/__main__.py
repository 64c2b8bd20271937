"""``python -m evorl_deap``: the ``evorl-deap`` command."""

import sys

from evorl_deap.cli import main

if __name__ == "__main__":
    sys.exit(main())
