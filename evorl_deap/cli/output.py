"""What the command prints about a run: its summary line, its roll-outs, and error lines.

Text read from a run folder may come from someone else's machine, so it passes through
:func:`printable` before it reaches the terminal.
"""

from __future__ import annotations

import sys

from evorl_deap.cli.options import PROG

__all__ = ["print_error", "print_rollout", "print_summary", "printable", "solved_text"]


def printable(text: str) -> str:
    """``text`` without control characters (a shared file must not drive the terminal)."""
    return "".join(c if c.isprintable() or c in "\n\t" else "?" for c in text)


def print_summary(summary: dict) -> None:
    """The run's final best, whether it solved the env, its cost, and its best instinct."""
    name = printable(str(summary["name"]))
    print(f"{name}: final best {summary['final_best']:.2f} ({solved_text(summary)}), "
          f"{summary['episodes']:,} training episodes, {summary['generations']} generations, "
          f"population instinct ratio {summary['final_instinct_ratio'] or 0.0:.2f}")
    if summary.get("best_tree"):
        print(f"best instinct: {printable(str(summary['best_tree']))}")


def solved_text(summary: dict) -> str:
    """``solved at N episodes``, ``not solved``, or, for a run whose best reached the
    threshold and then fell below it, ``not solved: reached T at N episodes, then fell below``."""
    at = summary.get("solved_at")
    if summary["solved"]:
        return f"solved at {at:,} episodes" if isinstance(at, int) else "solved"
    if isinstance(at, int):
        threshold = summary.get("reward_threshold")
        reached = f"reached {threshold:g}" if isinstance(threshold, (int, float)) else \
            "reached the threshold"
        return f"not solved: {reached} at {at:,} episodes, then fell below"
    return "not solved"


def print_rollout(result: dict) -> None:
    """A roll-out's returns and instinct ratio (:meth:`~evorl_deap.experiments.Policy.rollout`)."""
    returns = ", ".join(f"{r:.1f}" for r in result["returns"])
    print(f"roll-out returns: {returns} (instinct ratio {result['instinct_ratio']:.2f})")


def print_error(exc: BaseException) -> None:
    """``evorl-deap: error: <one line>`` on stderr; an ``OSError`` names its file."""
    if isinstance(exc, OSError) and exc.filename is not None:
        text = f"{exc.filename}: {exc.strerror or exc}"
    else:
        text = str(exc)
    print(f"{PROG}: error: {printable(' '.join(text.split()))}", file=sys.stderr)
