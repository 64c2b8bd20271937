"""The report's figures that read its tests, drawn with matplotlib's object API (headless).

Claims 1-2 share by share (one coloured square per test), how large each difference is (the
Hodges-Lehmann shift with its interval, share by share), who does the solving (per env and
Evo-RL method, its runs split by solved or not and by whether the best agent is the tree
alone) and whether each cell reproduces the paper's (ours against the paper's, cell by
cell). None is in the paper; each reads rows the report's tables already hold
(:func:`~evorl_deap.experiments.claims.claim_rows`,
:func:`~evorl_deap.experiments.tables.significance`,
:func:`~evorl_deap.experiments.instinct.instinct_trend`,
:func:`~evorl_deap.experiments.agreement.paper_agreement`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evorl_deap.experiments.claims import against_text
from evorl_deap.experiments.figures import _save, _suptitle
from evorl_deap.experiments.readings import ALPHA, HOLM_MARK
from evorl_deap.experiments.spec import EVO_METHODS, METHOD_LABELS

__all__ = ["METHOD_COLORS", "OUTCOME_COLORS", "SHIFT_COLORS", "SOLVER_KINDS", "plot_agreement",
           "plot_claims", "plot_shifts", "plot_solvers"]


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
    column per share and a last one for all shares at once, each square coloured by its
    test's outcome (Evo-RL ahead, level or behind at p < 0.05) and labelled with its p, marked
    ``†`` where Holm's correction over the table's tests keeps it under 0.05; ``rows`` are
    :func:`~evorl_deap.experiments.claims.claim_rows`'. Untested squares are white and say
    why (``not run``, ``n < 2``); shares outside an env's grid are left blank."""
    from matplotlib.colors import to_rgb
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    rows = [r for r in rows if r["preset"] == preset and r["claim"] in (1, 2)]
    if not rows:
        return None
    shares = sorted({s for r in rows for s in r["shares"]})
    columns = len(shares) + 1  # the last: all shares at once
    fig = Figure(figsize=(5.4 + 0.75 * len(shares), 1.5 + 0.3 * len(rows)), layout="constrained")
    ax = fig.add_subplot()
    image = np.ones((len(rows), columns, 3))
    for i, r in enumerate(rows):
        by_share = dict(zip(r["shares"], zip(r["outcomes"], r["p"], r["p_holm"])))
        by_share[None] = (r["overall_outcome"], r["overall_p"], r["overall_p_holm"])
        for j, share in enumerate([*shares, None]):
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
    ax.set_xticks(range(columns), [f"{s:.0%}" for s in shares] + ["all shares"])
    ax.set_yticks(range(len(rows)), [
        f"{r['env_id']}: {METHOD_LABELS[r['method']]} vs {against_text(r)}" for r in rows],
        fontsize=7)
    ax.set_xticks(np.arange(columns + 1) - 0.5, minor=True)
    ax.axvline(len(shares) - 0.5, color="0.3", linewidth=1.5)
    ax.set_yticks(np.arange(len(rows) + 1) - 0.5, minor=True)
    ax.grid(which="minor", color="white", linewidth=1.5)
    ax.tick_params(which="minor", length=0)
    ax.set_xlabel("rewardless share")
    ax.legend(handles=[Patch(color=c, label=f"Evo-RL {o}") for o, c in OUTCOME_COLORS.items()],
              loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    _suptitle(fig, f"Claims 1-2 share by share: two-sided Mann-Whitney U p of the re-scored "
                   f"final values, and over all shares van Elteren's stratified test, coloured "
                   f"at p < {ALPHA} ({HOLM_MARK}: also after Holm's correction over the claims "
                   f"table's tests; preset {preset})")
    return _save(fig, path)


#: The baselines of :func:`plot_shifts`: RL-only of the same preset, RL-only of other
#: settings (another preset, the zoo), EA-only.
SHIFT_COLORS = {"rl": "#2166ac", "rl-other": "#92c5de", "ea": "#e08214"}
# A panel whose values reach beyond this many times _LINEAR_WITHIN is linear within
# _LINEAR_WITHIN of 0 and logarithmic beyond, so a table's shift of hundreds and its
# baseline's of a few points stay readable side by side; any other panel is linear.
_LINEAR_WITHIN = 10.0
_SYMLOG_BEYOND = 3.0


def _baseline(row: dict) -> str:
    if row["comparison"].endswith(" vs ea"):
        return "ea"
    return "rl" if row["b_preset"] == row["preset"] else "rl-other"


def plot_shifts(rows: list[dict], preset: str, path: Path) -> Path | None:
    """How far each Evo-RL method of ``preset`` lies above its baselines, share by share: a
    panel per (env, method), a series per baseline, each point the Hodges-Lehmann shift of
    the re-scored final values with its 95% interval as a bar (filled where the test has
    p < 0.05), the axis linear within 10 of 0 and logarithmic beyond; ``rows`` are
    :func:`~evorl_deap.experiments.tables.significance`'s."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    rows = [r for r in rows if r["preset"] == preset and r["shift"] is not None]
    panels = sorted({(r["env_id"], r["comparison"].split(" vs ")[0]) for r in rows})
    if not panels:
        return None
    cols = min(3, len(panels))
    nrows = -(-len(panels) // cols)
    fig = Figure(figsize=(3.6 * cols + 1.6, 2.6 * nrows + 0.9), layout="constrained")
    axes = fig.subplots(nrows, cols, squeeze=False).reshape(-1)
    offsets = dict(zip(SHIFT_COLORS, (-0.012, 0.0, 0.012)))
    for ax, (env_id, method) in zip(axes, panels):
        ax.axhline(0.0, color="0.3", linewidth=0.8)
        mine = [r for r in rows if (r["env_id"], r["comparison"].split(" vs ")[0])
                == (env_id, method)]
        for r in mine:
            kind = _baseline(r)
            x, y = r["rewardless"] + offsets[kind], r["shift"]
            if r["shift_low"] is not None:
                ax.plot([x, x], [r["shift_low"], r["shift_high"]], color=SHIFT_COLORS[kind],
                        linewidth=1.6)
            ax.plot([x], [y], marker="o", markersize=5, color=SHIFT_COLORS[kind],
                    markerfacecolor=SHIFT_COLORS[kind] if r["significant"] else "white")
        reach = max(abs(v) for r in mine for v in (r["shift"], r["shift_low"], r["shift_high"])
                    if v is not None)
        if reach > _SYMLOG_BEYOND * _LINEAR_WITHIN:
            ax.set_yscale("symlog", linthresh=_LINEAR_WITHIN)
            ax.yaxis.set_major_formatter("{x:g}")
        ax.set_xticks(sorted({r["rewardless"] for r in mine}))
        ax.set_title(f"{env_id}: {METHOD_LABELS[method]}", fontsize=8)
        ax.set_xlabel("rewardless share", fontsize=7)
        ax.xaxis.set_major_formatter("{x:.0%}")
        ax.tick_params(labelsize=7)
    for ax in axes[len(panels):]:
        ax.set_axis_off()
    axes[0].set_ylabel("Evo-RL minus baseline (return)", fontsize=7)
    labels = {"rl": "vs RL-only", "rl-other": "vs RL-only (other settings)",
              "ea": "vs EA-only"}
    handles = [Line2D([], [], color=c, marker="o", label=labels[k])
               for k, c in SHIFT_COLORS.items()]
    fig.legend(handles=handles, loc="outside lower center", ncols=3, fontsize=7)
    _suptitle(fig, f"How far Evo-RL lies above each baseline: Hodges-Lehmann shift of the "
                   f"re-scored final values with its 95% interval (filled: p < {ALPHA}; "
                   f"preset {preset})")
    return _save(fig, path)


#: A colour per method in :func:`plot_agreement` (an Evo-RL method and its RL-only learner
#: share a hue, the Evo-RL one darker).
METHOD_COLORS = {"ea": "#737373", "q": "#9ecae1", "eq": "#08519c", "dqn": "#a1d99b",
                 "edqn": "#006d2c", "ppo": "#fdae6b", "eppo": "#a63603"}


def _marker(method: str) -> str:
    """Evo-RL methods are circles, their baselines squares."""
    return "o" if method in EVO_METHODS else "s"


def plot_agreement(rows: list[dict], path: Path) -> Path | None:
    """Ours against the paper's, cell by cell: a panel per env, a point per ``paper``-preset
    cell at (the paper's mean, ours) with both SEMs as bars, coloured by method (Evo-RL
    circles, baselines squares), on the diagonal where the two agree and above it where ours
    is higher; ``rows`` are :func:`~evorl_deap.experiments.agreement.paper_agreement`'s."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    envs = sorted({r["env_id"] for r in rows})
    if not envs:
        return None
    fig = Figure(figsize=(3.4 * len(envs) + 0.4, 4.0), layout="constrained")
    axes = fig.subplots(1, len(envs), squeeze=False)[0]
    for ax, env_id in zip(axes, envs):
        mine = [r for r in rows if r["env_id"] == env_id]
        values = [v for r in mine for v in (r["mean"], r["paper_mean"])]
        low, high = min(values), max(values)
        pad = 0.05 * (high - low or 1.0)
        ax.plot([low - pad, high + pad], [low - pad, high + pad], color="0.5", linewidth=0.8,
                linestyle="--")
        for r in mine:
            ax.errorbar(r["paper_mean"], r["mean"], xerr=r["paper_sem"], yerr=r["sem"],
                        color=METHOD_COLORS[r["method"]], linewidth=1.0,
                        marker=_marker(r["method"]), markersize=5)
        ax.set_title(env_id, fontsize=8)
        ax.set_xlabel("the paper's cell", fontsize=7)
        ax.tick_params(labelsize=7)
    axes[0].set_ylabel("ours (paper preset)", fontsize=7)
    present = [m for m in METHOD_COLORS if any(r["method"] == m for r in rows)]
    fig.legend(handles=[Line2D([], [], color=METHOD_COLORS[m], linestyle="none",
                               marker=_marker(m),
                               label=METHOD_LABELS[m]) for m in present],
               loc="outside lower center", ncols=len(present), fontsize=7)
    _suptitle(fig, "Does each cell reproduce the paper's? Final value, mean ± SEM, ours "
                   "against the paper's (dashed: equal; above it: ours higher)")
    return _save(fig, path)
