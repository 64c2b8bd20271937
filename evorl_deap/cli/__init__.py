"""The ``evorl-deap`` command: ``run``, ``reproduce``, ``report``, ``show`` and ``export``.

``evorl-deap run`` with no arguments evolves eQ-learning agents on CartPole-v0 with 30%
rewardless states for the paper's budget (about 2 minutes on 2 cores) and writes a report;
``reproduce`` runs the paper's grid (Tables 1-2) at a chosen scale; ``report`` turns run
folders into tables and figures; ``show`` prints a run's summary and best instinct, and can
roll the agent out; ``export`` copies finished runs' compact files (what a repository keeps
of a grid). Bad input, an unreadable or unwritable file, a forged checkpoint or a dead worker
gets one line on stderr and exit status 2, with nothing written before the inputs are
checked; Ctrl-C, or SIGTERM (``kill``, a job scheduler), leaves a run that ``--resume``
finishes (status 130).

Each subcommand is one module of this package (:mod:`evorl_deap.cli.run`, ``reproduce``,
``report``, ``show``, ``export``) with its ``add_parser`` and its ``command``; :func:`main`
parses and dispatches, and turns errors into exit statuses.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from evorl_deap.cli import export, report, reproduce, run, show
from evorl_deap.cli.options import PROG, Parser, UsageError
from evorl_deap.cli.output import print_error
from evorl_deap.experiments.parallel import exit_now, terminate_as_interrupt
from evorl_deap.experiments.spec import DEFAULT_BUDGET
from evorl_deap.kernels import interrupt_in

__all__ = ["DEFAULT_BUDGET", "EXIT_GRACE_SECONDS", "build_parser", "entry", "main"]

#: The subcommands, in the order ``--help`` lists them.
_SUBCOMMANDS = {"run": run, "reproduce": reproduce, "report": report, "show": show,
                "export": export}


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser (``evorl-deap --help``)."""
    from evorl_deap import __version__

    parser = Parser(prog=PROG, description="Evo-RL for DEAP: run, reproduce and report "
                    "the paper's experiments.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for module in _SUBCOMMANDS.values():
        module.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``evorl-deap`` and ``python -m evorl_deap``; returns the exit status."""
    from evorl_deap.evolution import CheckpointError, EvaluationError, WorkerError
    from evorl_deap.experiments.folder import FolderError

    os.environ.setdefault("MPLBACKEND", "Agg")
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        parser = build_parser()
        args = parser.parse_args(argv or ["run"])
        with terminate_as_interrupt():
            return _SUBCOMMANDS[args.command].command(args)
    except SystemExit as exc:  # --help and --version
        return exc.code if isinstance(exc.code, int) else 0
    except (UsageError, FolderError, CheckpointError, WorkerError, ValueError,
            TypeError, OSError) as exc:
        print_error(exc)
        return 2
    except EvaluationError as exc:
        print_error(exc)
        return 1
    except ImportError as exc:  # e.g. rendering without pygame
        print_error(exc)
        return 1
    except (KeyboardInterrupt, SystemError) as exc:
        # A SystemError can be a Ctrl-C that compiled code (a user's env) handed back.
        if isinstance(exc, SystemError) and interrupt_in(exc) is None:
            raise
        print(f"\n{PROG}: interrupted", file=sys.stderr)
        return 130


#: Seconds the interpreter may take to shut down after the command ends before the process
#: exits anyway (see :func:`entry`).
EXIT_GRACE_SECONDS = 10.0


def entry() -> None:
    """The console entry point (``evorl-deap``, ``python -m evorl_deap``): :func:`main`, then
    exit with its status. After a worker process was killed, the standard library's process
    pool can leave a thread that blocks the interpreter's shutdown; a daemon timer ends the
    process with the same status if shutdown takes longer than :data:`EXIT_GRACE_SECONDS`, so
    the command never hangs after it has said what happened."""
    import threading

    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    watchdog = threading.Timer(EXIT_GRACE_SECONDS, exit_now, (code,))
    watchdog.daemon = True
    watchdog.start()
    sys.exit(code)
