"""The paper's Tables 1-2 from pooled runs, as Markdown and CSV, with significance tests.

A cell reads ``mean ± SEM`` of the paper's final value (the best of the last generation;
RL-only: the last evaluation), then ``@ N`` (training episodes until the mean curve reached the
reward threshold) and a mark: ✓ solved (the paper's blue), ✗ not solved (red); solved means are
bold. In brackets follows the re-scored value, ``mean ± SEM`` of each run's final best agent on
100 fresh episodes (``n/a`` for run folders from before re-scoring; ``*`` when some trials lack
it and their last-generation value stands in). EA-only never trains on the rewardless reward,
so its runs (share 0) fill every row. The paper claims significance without a test; here each
Evo-RL cell is compared with its RL-only cell (of its own preset and of every other preset
the runs hold: the strongest baseline decides) and its EA-only cell by a two-sided Mann-Whitney U
test over the trials' re-scored values (``scipy.stats.mannwhitneyu``; no normality assumed):
the best of 30 noisy scores is biased upward against RL-only's single policy, a re-scored
agent is not. The effect size beside each p-value is the rank-biserial correlation
``r = 2 U / (n_a n_b) - 1`` (from -1: every trial of B above every trial of A, to +1: the
reverse; 0: no tendency), which says how large a difference is where ``p`` only says how
surprising. Beside it stands the difference in the values' own units: the Hodges-Lehmann shift
of A over B with its 95% confidence interval (:mod:`~evorl_deap.experiments.shift`), so a
"level" reading shows how large a difference its trials could have hidden.

Beside each cell stands the paper's (``paper_tables.json``, transcribed from its Tables 1-2:
mean ± SEM over its 10 trials, ``@ N`` and solved or not), ``n/a`` where the paper has no
such cell (its Table 1 has no MountainCar-v0 rows, its EA-only no 40-50% rows), and each cell
says over how many trials it pools and how many of them end solved (``2 of 3 runs solved``;
``n = 3`` for an env without a threshold), so a cell of an unfinished grid reads as one and a
solved mean is told from a cell of solved runs.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

from evorl_deap.evolution import PRESETS
from evorl_deap.experiments.readings import ALPHA
from evorl_deap.experiments.results import Cell
from evorl_deap.experiments.shift import hodges_lehmann
from evorl_deap.experiments.spec import EVO_METHODS, METHOD_LABELS, load_grid

__all__ = ["LEGEND", "check_complete", "format_cell", "format_paper", "format_rescored",
           "paper_cell", "rank_biserial", "row_keys", "significance", "table_rows", "write_tables"]

#: The line under every table that says what its numbers are.
LEGEND = (
    "Each cell: the best of the last generation (the paper's final value; RL-only: the last "
    "greedy evaluation), mean ± SEM over trials, `@ N` training episodes to the threshold, ✓ "
    "solved / ✗ not; in brackets the re-scored value: each run's final best agent (hall of fame; "
    "RL-only: the final policy) on 100 fresh episodes whose seeds no training or selection used. "
    "`re-scored n/a`: run folders from before re-scoring; `*`: some trials lack it and their "
    "last-generation value stands in. `k of n runs solved`: the cell's n trials, k of which end "
    "at or above the threshold (under the stopping rule: stopped solved)."
)

@cache
def _paper_tables() -> dict[str, Any]:
    text = resources.files("evorl_deap.experiments").joinpath("paper_tables.json").read_text()
    return json.loads(text)


def paper_cell(env_id: str, method: str, rewardless: float) -> dict[str, Any] | None:
    """The paper's cell (``mean``, ``sem``, ``solved``, ``solved_at``), or ``None`` where the
    paper has none."""
    for table in _paper_tables().values():
        cells = table.get(env_id, {}).get(method)
        if cells is not None:
            return cells.get(f"{rewardless:.1f}")
    return None


def format_paper(cell: dict[str, Any] | None) -> str:
    """The paper's cell in :func:`format_cell`'s words, or ``n/a``."""
    if cell is None:
        return "n/a"
    if cell["solved"]:
        at = cell["solved_at"]
        where = f" @ {at:,}" if at is not None else ""
        return f"**{cell['mean']:.1f}** ± {cell['sem']:.1f}{where} ✓"
    return f"{cell['mean']:.1f} ± {cell['sem']:.1f} ✗"


def rank_biserial(u: float, n_a: int, n_b: int) -> float:
    """The rank-biserial correlation of a Mann-Whitney ``U`` (sample A's statistic)."""
    return 2.0 * u / (n_a * n_b) - 1.0


#: Evo-RL method -> its RL-only counterpart.
COUNTERPART = {evo: learner for evo, learner in EVO_METHODS.items()}


def format_cell(cell: Cell | None) -> str:
    """The paper's cell text: ``**196.3** ± 0.3 @ 10,800 ✓`` or ``140.9 ± 20.2 ✗``."""
    if cell is None:
        return "n/a"
    if cell.solved:
        at = cell.solved_at
        where = f" @ {at:,}" if at is not None else ""
        return f"**{cell.mean:.1f}** ± {cell.sem:.1f}{where} ✓"
    return f"{cell.mean:.1f} ± {cell.sem:.1f} ✗"


def format_rescored(cell: Cell | None) -> str:
    """The re-scored value: ``190.1 ± 1.2``; ``n/a`` if no trial has one; a trailing ``*`` if
    some trials lack it (their last-generation value stands in)."""
    if cell is None or cell.rescored_missing == cell.n:
        return "n/a"
    mark = "*" if cell.rescored_missing else ""
    return f"{cell.rescored_mean:.1f} ± {cell.rescored_sem:.1f}{mark}"


def _values_label(*cells: Cell) -> str:
    """Which final values a test compared: re-scored, last generation, or a mix."""
    missing = sum(c.rescored_missing for c in cells)
    total = sum(c.n for c in cells)
    if missing == 0:
        return "re-scored"
    if missing == total:
        return "last generation (no re-scored values)"
    return f"re-scored ({missing} of {total} trials: last generation)"


def check_complete(complete: Sequence[str]) -> tuple[str, ...]:
    """``complete`` as a tuple of preset names.

    :raises ValueError: naming an entry that is not a preset.
    """
    complete = tuple(complete)
    for preset in complete:
        if preset not in PRESETS:
            raise ValueError(f"complete must name presets ({', '.join(sorted(PRESETS))}); "
                             f"got {preset!r}")
    return complete


def row_keys(cells: dict[tuple, Cell], grid: dict[str, Any] | None = None,
             complete: Sequence[str] = ()) -> list[tuple[str, str, float]]:
    """The table rows ``(preset, env_id, rewardless)``: every share any learner ran at
    (only share 0 where EA-only ran alone), and for each preset in ``complete`` every env and
    share of ``grid`` (default: the paper's), run or not."""
    keys = {(p, e, r) for (p, e, m, r) in cells if m != "ea"}
    for p, e, m, r in cells:
        if m == "ea" and not any(k[0] == p and k[1] == e for k in keys):
            keys.add((p, e, r))
    if complete:
        envs = (load_grid() if grid is None else grid)["envs"]
        keys |= {(p, e, float(r)) for p in complete for e, shares in envs.items()
                 for r in shares}
    return sorted(keys)


def lookup(cells: dict[tuple, Cell], preset: str, env_id: str, method: str,
           rewardless: float) -> Cell | None:
    """The cell of a table position; EA-only's is the same in every row of an env."""
    if method == "ea":
        found = [c for (p, e, m, _), c in cells.items() if (p, e, m) == (preset, env_id, "ea")]
        return found[0] if found else None
    return cells.get((preset, env_id, method, rewardless))


def table_rows(cells: dict[tuple, Cell], methods: list[str], grid: dict[str, Any] | None = None,
               complete: Sequence[str] = ()) -> list[dict[str, Any]]:
    """Long-format rows of one table: one per (preset, env, share, method) of
    :func:`row_keys`, for the presets named in ``complete`` and the settings that have a
    cell of one of ``methods`` (the zoo's DQN and PPO make no rows of Table 1)."""
    rows = []
    own = set(complete) | {k[0] for k in cells if k[2] in methods}
    for preset, env_id, share in row_keys(cells, grid, complete):
        if preset not in own:
            continue
        for method in methods:
            cell = lookup(cells, preset, env_id, method, share)
            rows.append({
                "preset": preset, "env_id": env_id, "rewardless": share, "method": method,
                "n": cell.n if cell else 0,
                "mean": round(cell.mean, 4) if cell else None,
                "sem": round(cell.sem, 4) if cell else None,
                "solved": cell.solved if cell else None,
                "runs_solved": cell.runs_solved if cell else None,
                "solved_at": cell.solved_at if cell else None,
                "rescored_mean": round(cell.rescored_mean, 4) if cell else None,
                "rescored_sem": round(cell.rescored_sem, 4) if cell else None,
                "rescored_missing": cell.rescored_missing if cell else None,
                "cell": format_cell(cell),
                "rescored_cell": format_rescored(cell),
                "paper_cell": format_paper(paper_cell(env_id, method, share)),
            })
    return rows


def _test(a: Cell | None, b: Cell | None) -> dict[str, Any] | None:
    if a is None or b is None:
        return None
    out: dict[str, Any] = {"values": _values_label(a, b), "mean_a": round(a.rescored_mean, 4),
                           "mean_b": round(b.rescored_mean, 4), "n_a": a.n, "n_b": b.n,
                           "u": None, "p": None, "effect_r": None, "significant": None,
                           "shift": None, "shift_low": None, "shift_high": None}
    if a.n >= 2 and b.n >= 2:
        from scipy import stats  # imported on use: slow to import, only reports need it
        res = stats.mannwhitneyu(a.rescored, b.rescored, alternative="two-sided")
        p = float(res.pvalue)
        out.update(u=float(res.statistic), p=None if math.isnan(p) else round(p, 6),
                   effect_r=round(rank_biserial(float(res.statistic), a.n, b.n), 4))
        out["significant"] = out["p"] is not None and out["p"] < ALPHA
    if out["p"] is not None:  # a NaN value leaves no p, and no shift either
        shift = hodges_lehmann(a.rescored, b.rescored)
        out.update(shift=round(shift.estimate, 4),
                   shift_low=None if shift.low is None else round(shift.low, 4),
                   shift_high=None if shift.high is None else round(shift.high, 4))
    return out


def significance(cells: dict[tuple, Cell]) -> list[dict[str, Any]]:
    """Evo-RL vs RL-only and Evo-RL vs EA-only, per (preset, env, share).

    Each Evo-RL cell meets its RL-only cell of the same preset and, where the runs hold
    them, the RL-only cells of every other preset (``b_preset``): the other preset's
    exploration may make the stronger baseline, and a claim should survive the strongest
    one. EA-only learns nothing, so no preset changes it: where a preset has no EA-only
    cell of its own, another preset's stands in (``b_preset`` says whose).
    """
    presets = sorted({k[0] for k in cells})
    rows = []
    for preset, env_id, share in row_keys(cells):
        for evo, rl in COUNTERPART.items():
            a = lookup(cells, preset, env_id, evo, share)
            if a is None:
                continue
            pairs = [(rl, p) for p in [preset] + [p for p in presets if p != preset]]
            ea = [p for p in [preset] + presets if lookup(cells, p, env_id, "ea", share)]
            pairs += [("ea", ea[0])] if ea else []
            for other, b_preset in pairs:
                res = _test(a, lookup(cells, b_preset, env_id, other, share))
                if res is not None:
                    rows.append({"preset": preset, "env_id": env_id, "rewardless": share,
                                 "comparison": f"{evo} vs {other}", "b_preset": b_preset,
                                 **res})
    return rows


def _csv(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return ""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def _display(rows: list[dict[str, Any]], methods: list[str]) -> list[list[str]]:
    """The table as people read it: a header, then one line per (preset, env, share)."""
    heads = [h for m in methods for h in (METHOD_LABELS[m], f"{METHOD_LABELS[m]} (paper)")]
    grid = [["Preset", "Environment", "Rewardless"] + heads]
    for i in range(0, len(rows), len(methods)):
        group = rows[i:i + len(methods)]
        first = group[0]
        cells = []
        for r in group:
            ours = "not run" if r["n"] == 0 else \
                f"{r['cell']} (re-scored {r['rescored_cell']}; {_trials(r)})"
            cells += [ours, r["paper_cell"]]
        grid.append([first["preset"], first["env_id"], f"{first['rewardless']:.0%}"] + cells)
    return grid


def _trials(row: dict[str, Any]) -> str:
    """How many trials a cell pools and, where its env has a threshold, how many end solved."""
    if row["runs_solved"] is None:
        return f"n = {row['n']}"
    return f"{row['runs_solved']} of {row['n']} run{'s' if row['n'] != 1 else ''} solved"


def _markdown(title: str, grid: list[list[str]], legend: str | None = None) -> str:
    lines = [f"### {title}", "", "| " + " | ".join(grid[0]) + " |", "|" + "---|" * len(grid[0])]
    lines += ["| " + " | ".join(row) + " |" for row in grid[1:]]
    if legend:
        lines += ["", legend]
    return "\n".join(lines) + "\n"


def _display_csv(grid: list[list[str]]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(grid)
    return buf.getvalue()


def _write_files(out: Path, files: dict[str, str]) -> dict[str, Path]:
    """Write ``{name: text}`` into the folder ``out``; ``{name: path}`` of what was written."""
    for name, text in files.items():
        (out / name).write_text(text)
    return {name: out / name for name in files}


def _comparison_text(a: str, b: str, preset: str, b_preset: str) -> str:
    text = f"{METHOD_LABELS[a]} vs {METHOD_LABELS[b]}"
    if b_preset == preset:
        return text
    return f"{text} ({b_preset})" if "/" in b_preset else f"{text} ({b_preset} preset)"


def _p_text(row: dict[str, Any]) -> str:
    if row["p"] is None:
        return "n/a (needs 2+ trials each)"
    return f"{row['p']:.4f}" + (" *" if row["significant"] else "")


def _shift_text(row: dict[str, Any]) -> str:
    if row["shift"] is None:
        return "n/a"
    if row["shift_low"] is None:
        return f"{row['shift']:+.1f} (too few trials for an interval)"
    return f"{row['shift']:+.1f} ({row['shift_low']:+.1f} to {row['shift_high']:+.1f})"


def write_tables(cells: dict[tuple, Cell], out: str | Path,
                 grid: dict[str, Any] | None = None,
                 complete: Sequence[str] = ()) -> dict[str, Path]:
    """Write every table of the grid spec that has runs, and the significance table.

    With presets named in ``complete``, every table of the grid is written with a row for
    each of its envs and shares under each of those presets, so a cell nobody has run yet
    reads ``not run`` beside the paper's.

    Each table is written three ways: ``<name>.md`` (Markdown), ``<name>.csv`` (one row per
    cell, with the numbers) and ``<name>_display.csv`` (the Markdown's grid, for e.g. a
    Sphinx ``csv-table``).

    :returns: ``{name: path}`` of the files written (``table1.md``, ``table1.csv``, ...).
    """
    complete = check_complete(complete)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    grid = load_grid() if grid is None else grid
    present = {m for (_, _, m, _) in cells}
    written: dict[str, Path] = {}
    for spec in grid.get("tables", []):
        methods = list(spec["methods"])
        if not complete and not present & set(methods):
            continue
        rows = table_rows(cells, methods, grid, complete)
        display = _display(rows, methods)
        files = {f"{spec['name']}.md": _markdown(spec["title"], display, LEGEND),
                 f"{spec['name']}.csv": _csv(rows),
                 f"{spec['name']}_display.csv": _display_csv(display)}
        written.update(_write_files(out, files))
    sig = significance(cells)
    display = [["Preset", "Environment", "Rewardless", "Comparison", "Values", "Mean A",
                "Mean B", "n A / n B", "p", "Effect r", "Shift A - B (95% CI)"]]
    for r in sig:
        a, b = r["comparison"].split(" vs ")
        effect = "n/a" if r["effect_r"] is None else f"{r['effect_r']:+.2f}"
        display.append([r["preset"], r["env_id"], f"{r['rewardless']:.0%}",
                        _comparison_text(a, b, r["preset"], r["b_preset"]), r["values"],
                        f"{r['mean_a']:.1f}", f"{r['mean_b']:.1f}", f"{r['n_a']} / {r['n_b']}",
                        _p_text(r), effect, _shift_text(r)])
    title = "Significance (two-sided Mann-Whitney U over trials' re-scored final values)"
    files = {"significance.md": _markdown(title, display), "significance.csv": _csv(sig),
             "significance_display.csv": _display_csv(display)}
    if not sig:
        files["significance.md"] += "\nNo Evo-RL cell has an RL-only or EA-only counterpart.\n"
    return {**written, **_write_files(out, files)}
