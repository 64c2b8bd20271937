"""Each paper-preset cell against the paper's number: Welch's test from summary statistics."""

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from evorl_deap.experiments.agreement import (
    PAPER_TRIALS,
    paper_agreement,
    write_agreement_table,
)
from evorl_deap.experiments.results import Cell, Run
from evorl_deap.experiments.tables import paper_cell

from .conftest import tiny


def _cell(method, share, values, preset="paper", env_id="CartPole-v0"):
    runs = [Run(Path("."), tiny(method=method, rewardless=share, seed=i),
                {"final_best": v, "final_rescored": v, "reward_threshold": 195.0}, [])
            for i, v in enumerate(values)]
    return Cell(preset, env_id, method, share, runs)


def _cells(*cells):
    return {(c.preset, c.env_id, c.method, c.rewardless): c for c in cells}


def _welch(values, mean, sem, n):
    """Welch's two-sided p written out: t over the unpooled standard error, degrees of freedom
    by Welch-Satterthwaite."""
    a = np.asarray(values, dtype=float)
    va, vb = a.var(ddof=1) / a.size, sem ** 2
    t = (a.mean() - mean) / math.sqrt(va + vb)
    df = (va + vb) ** 2 / (va ** 2 / (a.size - 1) + vb ** 2 / (n - 1))
    return 2 * stats.t.sf(abs(t), df)


def _spread(centre, sd, n=10):
    """``n`` values with mean ``centre`` and sample standard deviation ``sd``."""
    z = np.linspace(-1.0, 1.0, n)
    return list(centre + sd * z / z.std(ddof=1))


def test_a_cell_reads_agrees_above_or_below_by_welchs_p():
    """The paper's CartPole-v0 eQ-learning at 30%: 196.2 ± 0.4 over 10 trials, solved."""
    paper = paper_cell("CartPole-v0", "eq", 0.3)
    assert (paper["mean"], paper["sem"], paper["solved"]) == (196.2, 0.4, True)
    for centre, verdict in ((196.4, "agrees"), (199.0, "above the paper"),
                            (190.0, "below the paper")):
        values = _spread(centre, 1.5)
        [row] = paper_agreement(_cells(_cell("eq", 0.3, values)))
        assert row["verdict"] == verdict
        assert row["p"] == pytest.approx(_welch(values, 196.2, 0.4, PAPER_TRIALS), abs=1e-6)
        assert row["difference"] == pytest.approx(centre - 196.2, abs=1e-4)
        assert row["paper_solved"] is True and row["solved"] is (centre >= 195.0)


def test_only_the_paper_presets_cells_that_the_paper_has_are_compared():
    cells = _cells(_cell("eq", 0.3, _spread(196.0, 1.0)),
                   _cell("eq", 0.3, _spread(196.0, 1.0), preset="lineage"),
                   _cell("eq", 0.3, _spread(-115.0, 1.0), env_id="MountainCar-v0"),
                   _cell("ea", 0.0, _spread(150.0, 30.0)))
    rows = paper_agreement(cells)
    # EA-only's one cell (share 0) meets the paper's EA-only in each row of the table, whose
    # rows are the shares a learner ran at.
    assert [(r["env_id"], r["method"], r["rewardless"]) for r in rows] == [
        ("CartPole-v0", "ea", 0.3), ("CartPole-v0", "eq", 0.3)]
    assert rows[0]["paper_mean"] == 155.1


@pytest.mark.parametrize(("values", "p", "verdict"), [
    ([195.2] * 10, 1.0, "agrees"),          # no spread on either side, the same mean
    ([199.9] * 10, None, "not tested"),     # no spread on either side, different means
    ([199.9], None, "not tested"),          # one trial
])
def test_cells_without_spread_or_trials(values, p, verdict):
    """The paper's CartPole-v0 PPO at 0%: 195.2 ± 0.0."""
    assert paper_cell("CartPole-v0", "ppo", 0.0)["sem"] == 0.0
    [row] = paper_agreement(_cells(_cell("ppo", 0.0, values)))
    assert (row["p"], row["verdict"]) == (p, verdict)


def test_the_written_table_counts_its_verdicts(tmp_path):
    cells = _cells(_cell("eq", 0.3, _spread(196.4, 1.5)), _cell("q", 0.3, _spread(197.0, 1.0)),
                   _cell("ppo", 0.0, [199.9]))
    written = write_agreement_table(paper_agreement(cells), tmp_path)
    assert set(written) == {"agreement.md", "agreement.csv", "agreement_display.csv"}
    md = written["agreement.md"].read_text()
    assert "1 of 3 cells agree (p >= 0.05), 1 are above the paper's and 0 below" in md
    assert "1 not tested" in md and "the same as the paper's in 2 of 3" in md
    with open(written["agreement_display.csv"]) as f:
        display = list(csv.reader(f))
    assert display[0][-2:] == ["Verdict", "Solved: ours / paper"]
    assert ["CartPole-v0", "30%", "Q-learning"] == display[2][:3]
    assert display[2][-2:] == ["above the paper", "✓ / ✗"]
    assert write_agreement_table([], tmp_path / "none") == {}
    assert not (tmp_path / "none").exists()


def test_the_agreement_figure_draws_each_method_in_its_colour(tmp_path):
    """A method's colour is in the figure where it has cells (points, bars, legend) and not
    where it has none; two Q-learning cells with wide bars cover more than one eQ-learning
    cell with a narrow one; no rows, no figure."""
    from matplotlib import image

    from evorl_deap.experiments.verdict_figures import METHOD_COLORS, plot_agreement

    from .conftest import share_of_colour

    eq = _cell("eq", 0.3, _spread(196.0, 1.5))
    both = _cells(eq, _cell("q", 0.3, _spread(150.0, 30.0)), _cell("q", 0.0, _spread(190.0, 20.0)))
    pixels = image.imread(plot_agreement(paper_agreement(both), tmp_path / "a.png"))
    alone = image.imread(plot_agreement(paper_agreement(_cells(eq)), tmp_path / "b.png"))
    q, e = (share_of_colour(pixels, METHOD_COLORS[m]) for m in ("q", "eq"))
    assert q > 1.3 * e > 0
    assert share_of_colour(alone, METHOD_COLORS["eq"]) > 0
    assert share_of_colour(alone, METHOD_COLORS["q"]) == 0
    assert plot_agreement([], tmp_path / "c.png") is None
