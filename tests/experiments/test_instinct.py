"""The third claim's table (evorl_deap/experiments/instinct.py): trend per env and method."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib import image
from scipy import stats

from evorl_deap.experiments.instinct import instinct_trend, write_instinct_table
from evorl_deap.experiments.results import Cell, Run, load_runs, pool
from evorl_deap.experiments.verdict_figures import SOLVER_KINDS, plot_solvers

from .conftest import share_of_colour, tiny


def _cell(method: str, share: float, best: list[float], population: list[float],
          env_id: str = "CartPole-v0", solved: list[bool] | None = None) -> Cell:
    solved = solved if solved is not None else [False] * len(best)
    runs = [Run(Path("."), tiny(method=method, rewardless=share, seed=i),
                {"best_instinct_ratio": b, "final_instinct_ratio": p, "solved": s}, [])
            for i, (b, p, s) in enumerate(zip(best, population, solved))]
    return Cell("paper", env_id, method, share, runs)


def _cells(*cells: Cell) -> dict[tuple, Cell]:
    return {(c.preset, c.env_id, c.method, c.rewardless): c for c in cells}


def test_a_rising_instinct_has_a_positive_rho_and_a_falling_one_a_negative():
    """Trials tie on their share, so a strictly ordered rise gives rho < 1 (0.956 here)."""
    cells = _cells(_cell("eq", 0.0, [0.1, 0.2], [0.5, 0.6]),
                   _cell("eq", 0.3, [0.3, 0.4], [0.3, 0.4]),
                   _cell("eq", 0.5, [0.6, 0.7], [0.1, 0.2]))
    [row] = instinct_trend(cells)
    assert row["shares"] == [0.0, 0.3, 0.5] and row["n"] == [2, 2, 2]
    assert row["best_mean"] == [0.15, 0.35, 0.65]
    assert row["best_rho"] == pytest.approx(0.9562, abs=1e-4) and row["best_p"] < 0.05
    assert row["population_rho"] == pytest.approx(-0.9562, abs=1e-4)


def test_a_significant_trend_is_marked_so_that_rest_reads_it_plainly(tmp_path):
    """The display grid goes into a reST csv-table on the results page: the mark of a
    significant trend ends its cell, so docutils reads it as text, not an open emphasis."""
    docutils_core = pytest.importorskip("docutils.core")
    cells = _cells(_cell("eq", 0.0, [0.1, 0.2], [0.5, 0.6]),
                   _cell("eq", 0.3, [0.3, 0.4], [0.5, 0.6]),
                   _cell("eq", 0.5, [0.6, 0.7], [0.5, 0.6]))
    write_instinct_table(cells, tmp_path)
    with open(tmp_path / "instinct_display.csv") as f:
        row = dict(zip(*list(csv.reader(f))))
    assert row["Spearman rho, best agent"] == "+0.96 (p = 0.003) *"
    assert row["Spearman rho, population"] == "+0.00 (p = 1.000)"
    rst = (f".. csv-table:: t\n   :file: {tmp_path / 'instinct_display.csv'}\n"
           "   :header-rows: 1\n")
    warnings = io.StringIO()
    docutils_core.publish_doctree(rst, settings_overrides={
        "warning_stream": warnings, "file_insertion_enabled": True})
    assert warnings.getvalue() == ""


def test_no_trend_is_computed_where_it_cannot_be():
    """One share, fewer than three trials, or every ratio equal (the learner chose every
    action): rho and p are None and the table says n/a."""
    one_share = _cells(_cell("edqn", 0.3, [0.1, 0.2, 0.3], [0.1, 0.2, 0.3]))
    two_trials = _cells(_cell("edqn", 0.0, [0.1], [0.1]), _cell("edqn", 0.3, [0.2], [0.2]))
    all_zero = _cells(_cell("eppo", 0.0, [0.0, 0.0], [0.1, 0.2]),
                      _cell("eppo", 0.5, [0.0, 0.0], [0.3, 0.4]))
    for cells in (one_share, two_trials):
        [row] = instinct_trend(cells)
        assert row["best_rho"] is None and row["population_rho"] is None
    [row] = instinct_trend(all_zero)
    assert row["best_rho"] is None and row["population_rho"] == pytest.approx(0.8944, abs=1e-4)


def test_only_evo_rl_cells_make_rows():
    cells = _cells(_cell("ea", 0.0, [0.5, 0.6], [0.5, 0.6]), _cell("q", 0.0, [0.0], [0.0]),
                   _cell("eq", 0.0, [0.2, 0.3], [0.2, 0.3]),
                   _cell("eppo", 0.0, [0.2, 0.3], [0.2, 0.3], env_id="Acrobot-v1"))
    assert [(r["env_id"], r["method"]) for r in instinct_trend(cells)] == [
        ("Acrobot-v1", "eppo"), ("CartPole-v0", "eq")]


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.sampled_from([0.0, 0.1, 0.3, 0.5]),
                          st.floats(0, 1, allow_nan=False)), min_size=3, max_size=20))
def test_rho_is_scipys_spearman_over_every_trial(trials):
    by_share: dict[float, list[float]] = {}
    for share, ratio in trials:
        by_share.setdefault(share, []).append(ratio)
    cells = _cells(*[_cell("eq", s, v, v) for s, v in sorted(by_share.items())])
    [row] = instinct_trend(cells)
    shares = np.array([s for s in sorted(by_share) for _ in by_share[s]])
    values = np.array([x for s in sorted(by_share) for x in by_share[s]])
    if len(by_share) < 2 or np.unique(values).size < 2:
        assert row["best_rho"] is None
    else:
        want = stats.spearmanr(shares, values)
        assert row["best_rho"] == pytest.approx(want.statistic, abs=1e-4)
        assert row["best_p"] == pytest.approx(want.pvalue, abs=1e-5)


def test_the_written_table_of_real_runs(two_cell_runs, tmp_path):
    """Real tiny runs: the long CSV holds each share's trial means; the display grid one line
    per (preset, env, method) with a column per share; no Evo-RL cell, no files."""
    cells = pool(load_runs([two_cell_runs]))
    written = write_instinct_table(cells, tmp_path)
    assert set(written) == {"instinct.md", "instinct.csv", "instinct_display.csv"}
    with open(tmp_path / "instinct.csv") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        cell = cells[("paper", "CartPole-v0", "eq", float(r["rewardless"]))]
        want = np.mean([run.summary["best_instinct_ratio"] for run in cell.runs])
        assert float(r["best_mean"]) == pytest.approx(want, abs=1e-4)
    with open(tmp_path / "instinct_display.csv") as f:
        grid = list(csv.reader(f))
    assert grid[0][:5] == ["Preset", "Environment", "Method", "0%", "30%"]
    assert len(grid) == 2 and grid[1][2] == "eQ-learning"
    assert "Claim 3" in (tmp_path / "instinct.md").read_text()
    rl_only = {k: c for k, c in cells.items() if k[2] != "eq"}
    assert write_instinct_table(rl_only, tmp_path / "none") == {}


def test_who_solves_counts_the_best_agents_that_are_the_tree_alone(tmp_path):
    """Of the runs that end solved, and of the others, those whose best agent's instinct ratio
    is exactly 1.00 (a ratio of 0.999 is a learner that chose one step in a thousand)."""
    cells = _cells(_cell("eq", 0.0, [1.0, 1.0, 0.4], [0.5] * 3, solved=[True, True, True]),
                   _cell("eq", 0.3, [1.0, 0.999, 1.0], [0.5] * 3, solved=[True, False, False]))
    [row] = instinct_trend(cells)
    assert row["solved"] == [3, 1]
    assert row["tree_alone_solved"] == [2, 1] and row["tree_alone_other"] == [0, 1]
    write_instinct_table(cells, tmp_path)
    with open(tmp_path / "instinct_display.csv") as f:
        shown = dict(zip(*list(csv.reader(f))))
    assert shown["Tree alone: solved runs"] == "3 of 4"
    assert shown["Tree alone: other runs"] == "1 of 2"
    with open(tmp_path / "instinct.csv") as f:
        long = list(csv.DictReader(f))
    assert [(r["solved"], r["tree_alone_solved"], r["tree_alone_other"]) for r in long] == [
        ("3", "2", "0"), ("1", "1", "1")]



def test_the_solvers_figure_draws_each_kind_of_run_in_proportion(tmp_path):
    """Nine runs solved by a tree alone against three solved with a learner: the first
    colour covers about three times the second; no run of the other two kinds, so their
    colours are the legend's patches only; another preset has no bar, so no figure."""
    cells = _cells(_cell("eq", 0.0, [1.0] * 9 + [0.5] * 3, [0.5] * 12, solved=[True] * 12))
    pixels = image.imread(plot_solvers(instinct_trend(cells), "paper", tmp_path / "s.png"))
    shares = [share_of_colour(pixels, c) for _, c in SOLVER_KINDS]
    assert shares[0] == pytest.approx(3 * shares[1], rel=0.15)
    assert max(shares[2:]) < shares[1] / 10
    assert plot_solvers(instinct_trend(cells), "lineage", tmp_path / "t.png") is None
