"""Does a cell reproduce the paper's? Each ``paper``-preset cell against the paper's number.

Tables 1-2 set each cell beside the paper's; this table says, cell by cell, whether the two
differ by more than their trials' spread explains. The paper publishes a cell as mean ± SEM
over its 10 trials and no trial values, so no rank test is possible: the test is Welch's
two-sample t-test from the two cells' means, standard deviations (SEM x sqrt(trials)) and
trial counts (``scipy.stats.ttest_ind_from_stats``, unequal variances), on the paper's final
value (the best of the last generation; RL-only: the last evaluation), which is what the paper
reports, not our re-scored one. A cell reads ``agrees`` at p >= 0.05, else ``above the paper``
or ``below the paper``; both cells without spread (every trial the same, as at CartPole-v0's
ceiling of 200) read ``agrees`` when their means are equal and are left untested otherwise.
Beside the verdict stands whether each cell is solved (its mean at the threshold), since a
cell can agree in value and differ in that, or the reverse. Only the ``paper`` preset is
compared (the other presets and the zoo's settings are ours), and only where the paper has a
cell (its Table 1 has no MountainCar-v0 rows, its EA-only no 40-50% rows).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from evorl_deap.experiments.readings import ALPHA, direction
from evorl_deap.experiments.results import Cell
from evorl_deap.experiments.spec import METHOD_LABELS, METHODS
from evorl_deap.experiments.tables import (
    _csv,
    _display_csv,
    _markdown,
    _write_files,
    lookup,
    paper_cell,
    row_keys,
)

__all__ = ["PAPER_TRIALS", "paper_agreement", "write_agreement_table"]

#: Trials per cell of the paper's Tables 1-2.
PAPER_TRIALS = 10
#: The preset whose cells are the paper's protocol.
_PRESET = "paper"


def _welch_p(cell: Cell, paper: dict[str, Any]) -> float | None:
    """Welch's two-sided p of ``cell``'s final values against the paper's cell; ``None`` if
    ours has one trial, or neither has spread and the means differ."""
    if cell.n < 2:
        return None
    # Equal trials have no spread, whatever rounding their mean's deviations leave.
    ours_sd = cell.sem * math.sqrt(cell.n) if np.ptp(cell.finals) > 0 else 0.0
    paper_sd = paper["sem"] * math.sqrt(PAPER_TRIALS)
    if ours_sd == 0.0 and paper_sd == 0.0:
        return 1.0 if round(cell.mean, 1) == paper["mean"] else None
    from scipy import stats  # imported on use: slow to import, only reports need it

    res = stats.ttest_ind_from_stats(cell.mean, ours_sd, cell.n, paper["mean"], paper_sd,
                                     PAPER_TRIALS, equal_var=False)
    return float(res.pvalue)


def _verdict(p: float | None, difference: float) -> str:
    if p is None:
        return "not tested"
    return direction(p, difference, ("agrees", "above the paper", "below the paper"))


def paper_agreement(cells: dict[tuple, Cell]) -> list[dict[str, Any]]:
    """One row per finished ``paper``-preset cell that the paper has, in table order: both
    cells' means and SEMs, our trials, the difference, Welch's p, the verdict and whether
    each is solved."""
    rows = []
    for preset, env_id, share in row_keys(cells):
        if preset != _PRESET:
            continue
        for method in METHODS:
            cell = lookup(cells, preset, env_id, method, share)
            paper = paper_cell(env_id, method, share)
            if cell is None or paper is None:
                continue
            difference = cell.mean - paper["mean"]
            p = _welch_p(cell, paper)
            rows.append({
                "env_id": env_id, "rewardless": share, "method": method, "n": cell.n,
                "mean": round(cell.mean, 4), "sem": round(cell.sem, 4),
                "paper_mean": paper["mean"], "paper_sem": paper["sem"],
                "difference": round(difference, 4), "p": None if p is None else round(p, 6),
                "verdict": _verdict(p, difference), "solved": bool(cell.solved),
                "paper_solved": bool(paper["solved"]),
            })
    return rows


def _solved_text(solved: bool) -> str:
    return "✓" if solved else "✗"


def write_agreement_table(rows: list[dict[str, Any]], out: str | Path) -> dict[str, Path]:
    """Write :func:`paper_agreement`'s ``rows`` as ``agreement.md`` / ``agreement.csv`` /
    ``agreement_display.csv`` into ``out`` (nothing where there are no rows).

    :returns: ``{name: path}`` of the files written.
    """
    if not rows:
        return {}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    display = [["Environment", "Rewardless", "Method", "Ours", "Paper", "Difference",
                "p (Welch)", "Verdict", "Solved: ours / paper"]]
    for r in rows:
        p = "n/a" if r["p"] is None else f"{r['p']:.4f}"
        display.append([r["env_id"], f"{r['rewardless']:.0%}", METHOD_LABELS[r["method"]],
                        f"{r['mean']:.1f} ± {r['sem']:.1f} (n = {r['n']})",
                        f"{r['paper_mean']:.1f} ± {r['paper_sem']:.1f}",
                        f"{r['difference']:+.1f}", p, r["verdict"],
                        f"{_solved_text(r['solved'])} / {_solved_text(r['paper_solved'])}"])
    counts = {v: sum(r["verdict"] == v for r in rows)
              for v in ("agrees", "above the paper", "below the paper", "not tested")}
    same = sum(r["solved"] == r["paper_solved"] for r in rows)
    legend = (f"Each `paper`-preset cell's final value (mean ± SEM over its trials) against the "
              f"paper's (over its {PAPER_TRIALS}), two-sided Welch t-test from the two cells' "
              f"summary statistics (the paper gives no trial values): {counts['agrees']} of "
              f"{len(rows)} cells agree (p >= {ALPHA}), {counts['above the paper']} are above "
              f"the paper's and {counts['below the paper']} below; {counts['not tested']} "
              f"not tested (one trial, or no spread on either side and different means). "
              f"Solved or not: the same as the paper's in {same} of {len(rows)}. "
              f"Uncorrected for the number of tests.")
    title = "Does each cell reproduce the paper's? (paper preset, final values)"
    files = {"agreement.md": _markdown(title, display, legend), "agreement.csv": _csv(rows),
             "agreement_display.csv": _display_csv(display)}
    return _write_files(out, files)
