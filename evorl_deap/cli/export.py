"""``evorl-deap export``: the compact files of finished runs, as a repository keeps a grid.

A grid that outlasts a sitting, or moves to another machine, keeps what its tables need
(:func:`~evorl_deap.experiments.export_runs`: each finished run's configuration, summary,
packed logbook and best tree; never a checkpoint or a learned state). Copied back under a
``reproduce --out`` folder, those runs count as finished and are never rerun.
"""

from __future__ import annotations

from evorl_deap.cli.options import UsageError, check_paths

__all__ = ["add_parser", "command"]


def add_parser(sub) -> None:
    """Add ``export`` and its options to the subcommands ``sub``."""
    export = sub.add_parser("export", help="the compact files of finished runs")
    export.add_argument("runs", nargs="+", metavar="RUN",
                        help="run folders, or folders holding them")
    export.add_argument("--out", required=True, help="folder to copy the compact runs into")


def command(args) -> int:
    """Copy the finished runs' compact files, print each run folder written; 0."""
    from pathlib import Path

    from evorl_deap.experiments.export import export_runs

    check_paths(args)
    out = Path(args.out).resolve()
    for run in args.runs:
        source = Path(run).resolve()
        if out == source or source in out.parents:
            raise UsageError(f"--out {args.out} is inside {run}: export into a folder of "
                             f"its own")
    written = export_runs(args.runs, args.out)
    for folder in written:
        print(folder)
    print(f"export: {len(written)} run folder{'s' if len(written) != 1 else ''} written "
          f"to {args.out} (finished runs only; those already there unchanged)")
    return 0
