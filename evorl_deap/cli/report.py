"""``evorl-deap report``: tables and figures from run folders (or folders holding them)."""

from __future__ import annotations

from evorl_deap.cli.options import check_paths

__all__ = ["add_parser", "command"]


def add_parser(sub) -> None:
    """Add ``report`` and its options to the subcommands ``sub``."""
    report = sub.add_parser("report", help="tables and figures from run folders")
    report.add_argument("runs", nargs="+", metavar="RUN",
                             help="run folders, or folders holding them")
    report.add_argument("--out", default="report", help="report folder (default report)")
    report.add_argument("--complete", nargs="+", default=[], metavar="PRESET",
                        help="give these presets a table row for every env and share of the "
                             "paper's grid, 'not run' where no run is finished")


def command(args) -> int:
    """Write the report and print the path of every file written; 0."""
    from evorl_deap.experiments.report import write_report

    check_paths(args)
    written = write_report(args.runs, args.out, complete=args.complete)
    for name in sorted(written):
        print(written[name])
    return 0
