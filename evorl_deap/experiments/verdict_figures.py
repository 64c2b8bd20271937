"""The report's figures that read its tests, drawn with matplotlib's object API (headless).

Claims 1-2 share by share (one coloured square per test) and who does the solving (per env
and Evo-RL method, its runs split by solved or not and by whether the best agent is the tree
alone). Neither is in the paper; both read rows the report's tables already hold
(:func:`~evorl_deap.experiments.claims.claim_rows`,
:func:`~evorl_deap.experiments.instinct.instinct_trend`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evorl_deap.experiments.claims import ALPHA, HOLM_MARK, against_text
from evorl_deap.experiments.figures import _save, _suptitle
from evorl_deap.experiments.spec import METHOD_LABELS

__all__ = ["OUTCOME_COLORS", "SOLVER_KINDS", "plot_claims", "plot_solvers"]


#: The four kinds of run in :func:`plot_solvers`, with their colours.
SOLVER_KINDS = (("solved, tree alone", "#1b7837"), ("solved, tree and learner", "#a6dba0"),
                ("not solved, tree alone", "#762a83"), ("not solved, tree and learner", "#e7d4e8"))
#: Their counts' text colours (white on the dark ones).
_SOLVER_TEXT = ("white", "black", "white", "black")


def plot_solvers(rows: list[dict], preset: str, path: Path) -> Path | None:
    """Who does the solving, per env and Evo-RL method of ``preset``: a bar of its runs over
    every share, split into those that end solved or not and, of each, those whose best agent
    is the tree alone (instinct ratio 1.00) or not; ``rows`` are
    :func:`~evorl_deap.experiments.instinct.instinct_trend`'s."""
    from matplotlib.figure import Figure

    rows = [r for r in rows if r["preset"] == preset]
    if not rows:
        return None
    fig = Figure(figsize=(8.0, 1.4 + 0.35 * len(rows)), layout="constrained")
    ax = fig.add_subplot()
    for i, r in enumerate(rows):
        solved, alone_solved, alone_other = (sum(r[k]) for k in
                                             ("solved", "tree_alone_solved", "tree_alone_other"))
        counts = (alone_solved, solved - alone_solved, alone_other,
                  sum(r["n"]) - solved - alone_other)
        left = 0
        for count, (label, color), ink in zip(counts, SOLVER_KINDS, _SOLVER_TEXT):
            ax.barh(i, count, left=left, color=color, edgecolor="white",
                    label=label if i == 0 else None)
            if count:
                ax.text(left + count / 2, i, str(count), ha="center", va="center", fontsize=7,
                        color=ink)
            left += count
    ax.set_yticks(range(len(rows)),
                  [f"{r['env_id']}: {METHOD_LABELS[r['method']]}" for r in rows], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("runs (every share)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    _suptitle(fig, f"Who does the solving: runs that end solved or not, and whether their best "
                   f"agent is the tree alone (preset {preset})")
    return _save(fig, path)


#: The colour of a test's outcome in :func:`plot_claims` (white: not tested).
OUTCOME_COLORS = {"ahead": "#5aae61", "level": "#d9d9d9", "behind": "#d6604d"}


def plot_claims(rows: list[dict], preset: str, path: Path) -> Path | None:
    """Claims 1 and 2 of ``preset`` as a grid: a line per (env, Evo-RL method, baseline), a
    column per share, each square coloured by its test's outcome (Evo-RL ahead, level or
    behind at p < 0.05) and labelled with its p, marked ``†`` where Holm's correction over the
    table's tests keeps it under 0.05; ``rows`` are
    :func:`~evorl_deap.experiments.claims.claim_rows`'. Untested squares are white and say
    why (``not run``, ``n < 2``); shares outside an env's grid are left blank."""
    from matplotlib.colors import to_rgb
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    rows = [r for r in rows if r["preset"] == preset and r["claim"] in (1, 2)]
    if not rows:
        return None
    shares = sorted({s for r in rows for s in r["shares"]})
    fig = Figure(figsize=(4.6 + 0.75 * len(shares), 1.5 + 0.3 * len(rows)), layout="constrained")
    ax = fig.add_subplot()
    image = np.ones((len(rows), len(shares), 3))
    for i, r in enumerate(rows):
        by_share = dict(zip(r["shares"], zip(r["outcomes"], r["p"], r["p_holm"])))
        for j, share in enumerate(shares):
            if share not in by_share:
                continue
            outcome, p, p_holm = by_share[share]
            image[i, j] = to_rgb(OUTCOME_COLORS.get(outcome, "white"))
            text = outcome if p is None else f"{p:.3f}" if p >= 0.001 else "< 0.001"
            if p_holm is not None and p_holm < ALPHA:
                text += f" {HOLM_MARK}"
            ax.text(j, i, text, ha="center", va="center",
                    fontsize=6.5, color="black" if p is not None else "0.45")
    ax.imshow(image, aspect="auto", interpolation="nearest")
    ax.set_xticks(range(len(shares)), [f"{s:.0%}" for s in shares])
    ax.set_yticks(range(len(rows)), [
        f"{r['env_id']}: {METHOD_LABELS[r['method']]} vs {against_text(r)}" for r in rows],
        fontsize=7)
    ax.set_xticks(np.arange(len(shares) + 1) - 0.5, minor=True)
    ax.set_yticks(np.arange(len(rows) + 1) - 0.5, minor=True)
    ax.grid(which="minor", color="white", linewidth=1.5)
    ax.tick_params(which="minor", length=0)
    ax.set_xlabel("rewardless share")
    ax.legend(handles=[Patch(color=c, label=f"Evo-RL {o}") for o, c in OUTCOME_COLORS.items()],
              loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    _suptitle(fig, f"Claims 1-2 share by share: two-sided Mann-Whitney U p of the re-scored "
                   f"final values, coloured at p < 0.05 ({HOLM_MARK}: also after Holm's "
                   f"correction over the claims table's tests; preset {preset})")
    return _save(fig, path)
