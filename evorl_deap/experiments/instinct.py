"""The paper's third claim as a table: does the instinct's share grow with the rewardless share?

The paper (its Figure 7) reads the instinct ratio, the share of maturity steps whose action the
behaviour tree chose, rising with the share of rewardless states. Per (preset, env, Evo-RL
method) this table gives it two ways per share, each as mean over trials:

* ``best``: the run's final best agent (hall of fame) in its own maturity, the agent the tables
  score; ``0.00`` means the learner chose every action of the agent that solved.
* ``population``: the last generation's population average (what the figure
  ``instinct_ratio_<preset>.png`` plots).

and a trend test for each over every trial of every share: Spearman's rank correlation of the
instinct ratio with the share (``scipy.stats.spearmanr``; positive: the instinct takes more as
rewards get scarcer), with its two-sided p. ``n/a`` where fewer than three trials or two shares
are finished, or every ratio is equal.

Beside them, who does the solving: of the row's runs that end solved, how many end with a best
agent that is the tree alone (instinct ratio 1.00: its learner chose no action), and the same
of the runs that do not. Where the first count is high and the second low, evolution found a
tree that solves the env by itself and the learner did not take part in the solving.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from evorl_deap.experiments.readings import ALPHA
from evorl_deap.experiments.results import Cell
from evorl_deap.experiments.spec import EVO_METHODS, METHOD_LABELS
from evorl_deap.experiments.tables import _display_csv, _markdown, _write_files

__all__ = ["instinct_trend", "write_instinct_table"]

#: The two readings of a run's instinct ratio: ``(name, Cell property)``.
READINGS = (("best", "best_instinct"), ("population", "instinct"))


def _spearman(shares: np.ndarray, values: np.ndarray) -> tuple[float | None, float | None]:
    if values.size < 3 or np.unique(shares).size < 2 or np.unique(values).size < 2:
        return None, None
    from scipy import stats  # imported on use: slow to import, only reports need it
    res = stats.spearmanr(shares, values)
    rho, p = float(res.statistic), float(res.pvalue)
    if math.isnan(rho):
        return None, None
    return round(rho, 4), round(p, 6)


def instinct_trend(cells: dict[tuple, Cell]) -> list[dict[str, Any]]:
    """One row per (preset, env, Evo-RL method) with finished cells: the shares, per share the
    trial count and the mean ``best`` / ``population`` instinct ratios, Spearman's rho and
    p of each reading against the share over all trials (``None`` where not computable), and
    per share ``solved`` (trials that end solved) and ``tree_alone_solved`` /
    ``tree_alone_other`` (of the trials that do / do not, those whose best agent's instinct
    ratio is 1.00)."""
    groups: dict[tuple[str, str, str], list[Cell]] = {}
    for (preset, env_id, method, _), cell in sorted(cells.items()):
        if method in EVO_METHODS:
            groups.setdefault((preset, env_id, method), []).append(cell)
    rows = []
    for (preset, env_id, method), group in groups.items():
        group.sort(key=lambda c: c.rewardless)
        row: dict[str, Any] = {"preset": preset, "env_id": env_id, "method": method,
                               "shares": [c.rewardless for c in group],
                               "n": [c.n for c in group]}
        shares = np.concatenate([np.full(c.n, c.rewardless) for c in group])
        for name, key in READINGS:
            per_cell = [np.asarray(getattr(c, key), dtype=np.float64) for c in group]
            row[f"{name}_mean"] = [round(float(v.mean()), 4) for v in per_cell]
            row[f"{name}_rho"], row[f"{name}_p"] = _spearman(shares, np.concatenate(per_cell))
        solved = [c.trials_solved for c in group]
        alone = [np.asarray(c.best_instinct, dtype=np.float64) == 1.0 for c in group]
        row["solved"] = [int(s.sum()) for s in solved]
        row["tree_alone_solved"] = [int((a & s).sum()) for a, s in zip(alone, solved)]
        row["tree_alone_other"] = [int((a & ~s).sum()) for a, s in zip(alone, solved)]
        rows.append(row)
    return rows


def _trend_text(rho: float | None, p: float | None) -> str:
    if rho is None:
        return "n/a"
    # The mark ends the cell, as in the significance table: "*)" would open an emphasis in
    # reST (the results page's csv-table) and leave it unclosed.
    return f"{rho:+.2f} (p = {p:.3f})" + (" *" if p < ALPHA else "")


def _display(rows: list[dict[str, Any]]) -> list[list[str]]:
    shares = sorted({s for r in rows for s in r["shares"]})
    grid = [["Preset", "Environment", "Method", *[f"{s:.0%}" for s in shares],
             "Spearman rho, best agent", "Spearman rho, population",
             "Tree alone: solved runs", "Tree alone: other runs"]]
    for r in rows:
        by_share = {s: i for i, s in enumerate(r["shares"])}
        cells = []
        for s in shares:
            i = by_share.get(s)
            cells.append("not run" if i is None else
                         f"{r['best_mean'][i]:.2f} / {r['population_mean'][i]:.2f} "
                         f"(n = {r['n'][i]})")
        solved, trials = sum(r["solved"]), sum(r["n"])
        grid.append([r["preset"], r["env_id"], METHOD_LABELS[r["method"]], *cells,
                     _trend_text(r["best_rho"], r["best_p"]),
                     _trend_text(r["population_rho"], r["population_p"]),
                     f"{sum(r['tree_alone_solved'])} of {solved}",
                     f"{sum(r['tree_alone_other'])} of {trials - solved}"])
    return grid


def write_instinct_table(cells: dict[tuple, Cell], out: str | Path) -> dict[str, Path]:
    """Write ``instinct.md`` / ``instinct.csv`` / ``instinct_display.csv`` into ``out`` (nothing
    where no Evo-RL cell has finished).

    :returns: ``{name: path}`` of the files written.
    """
    rows = instinct_trend(cells)
    if not rows:
        return {}
    out = Path(out)
    display = _display(rows)
    long = [["preset", "env_id", "method", "rewardless", "n", "best_mean", "population_mean",
             "best_rho", "best_p", "population_rho", "population_p", "solved",
             "tree_alone_solved", "tree_alone_other"]]
    for r in rows:
        for i, share in enumerate(r["shares"]):
            long.append([r["preset"], r["env_id"], r["method"], share, r["n"][i],
                         r["best_mean"][i], r["population_mean"][i], r["best_rho"],
                         r["best_p"], r["population_rho"], r["population_p"], r["solved"][i],
                         r["tree_alone_solved"][i], r["tree_alone_other"][i]])
    legend = ("Each share: the instinct ratio (share of maturity steps whose action the tree "
              "chose) of the final best agent / of the last generation's population, mean over "
              "trials. Spearman rho: every trial's ratio against its share (positive: the "
              f"instinct takes more as rewards get scarcer), two-sided p; * p < {ALPHA}. Tree "
              "alone, over every share: of the runs that end solved (and of the others), how "
              "many end with a best agent of instinct ratio 1.00, the tree alone.")
    md = _markdown("Claim 3: the instinct ratio against the rewardless share", display, legend)
    files = {"instinct.md": md, "instinct.csv": _display_csv(long),
             "instinct_display.csv": _display_csv(display)}
    return _write_files(out, files)
