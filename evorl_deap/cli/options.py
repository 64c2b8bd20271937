"""What the subcommands' parsers share: one-line usage errors, the value types, the common
options, and the path checks made before anything runs.

Every bad value becomes one :class:`UsageError` (argparse's usage block is not printed), which
:func:`evorl_deap.cli.main` reports as one line with exit status 2.
"""

from __future__ import annotations

import argparse
import ast
import json

__all__ = ["PROG", "Parser", "UsageError", "add_parallel", "add_trust", "bins", "check_paths",
           "fraction", "key_value", "positive", "scale"]

PROG = "evorl-deap"


class UsageError(Exception):
    """Bad command-line input, reported as one line."""


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block) that main() turns into status 2."""

    def error(self, message: str):
        raise UsageError(message)


def fraction(text: str) -> float:
    """``0.3`` or ``30%``: a share in [0, 1]."""
    try:
        value = float(text.rstrip("%")) / (100.0 if text.endswith("%") else 1.0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1] (or 0%-100%); got {text!r}")
    return value


def positive(text: str) -> int:
    """An integer >= 1, with optional ``,`` or ``_`` separators (``60,000``)."""
    try:
        value = int(text.replace(",", "").replace("_", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1; got {text!r}")
    return value


def scale(text: str) -> float:
    """A fraction of the paper's budget, in (0, 1]."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 1]; got {text!r}")
    return value


def _value(text: str):
    """A command-line value: JSON (``false``, ``3``, ``[4, 4]``, ``"x"``), else a Python
    literal (``False``, ``(4, 4)``), else the text itself (``8x8``). Never evaluated as code."""
    try:
        return json.loads(text)
    except ValueError:
        pass
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
        return text


def key_value(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` with an identifier ``KEY``; the value is read as :func:`_value` says."""
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key.isidentifier():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE with an identifier KEY; got {text!r}")
    return key, _value(value.strip())


def bins(text: str):
    """``N`` (one count for every dimension) or ``N,N,...`` (one per dimension)."""
    try:
        counts = [int(part) for part in text.replace(" ", "").split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer or integers separated by commas; "
                                         f"got {text!r}") from None
    if any(c < 1 for c in counts):
        raise argparse.ArgumentTypeError(f"bins must be >= 1; got {text!r}")
    return counts[0] if len(counts) == 1 else tuple(counts)


def add_trust(p: argparse.ArgumentParser) -> None:
    """``--trust-checkpoint``, for the commands that resume."""
    p.add_argument("--trust-checkpoint", action="store_true",
                   help="resume from a checkpoint signed with another key (one you moved "
                   "from another machine); it is unpickled, so only for files you trust")


def add_parallel(p: argparse.ArgumentParser, default_workers: int) -> None:
    """The ``parallelism`` group: ``--workers`` and ``--ray-address``."""
    g = p.add_argument_group("parallelism")
    g.add_argument("--workers", type=positive, default=default_workers,
                   help=f"worker processes (default {default_workers})")
    g.add_argument("--ray-address", default=None, metavar="ADDR",
                   help='run on a Ray cluster ("auto", "ray://host:10001", or "local")')


def check_paths(args) -> None:
    """One-line refusals of path options before anything runs: empty paths, and
    ``--resume`` with ``--force``."""
    for option in ("out", "report", "spec"):
        value = getattr(args, option, None)
        if value is not None and not str(value).strip():
            raise UsageError(f"--{option} must name a path; got an empty string")
    for option in ("run", "runs"):
        values = getattr(args, option, None)
        values = [values] if isinstance(values, str) else values or []
        if any(not str(v).strip() for v in values):
            raise UsageError(f"{option.upper().rstrip('S')} must name a folder; got an empty "
                             f"string")
    if getattr(args, "resume", False) and getattr(args, "force", False):
        raise UsageError("--resume and --force exclude each other: --resume continues the run "
                         "in --out, --force replaces it; pass one")
