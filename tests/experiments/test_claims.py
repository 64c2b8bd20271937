"""The claims table (evorl_deap/experiments/claims.py): the tests read as verdicts."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib import image
from scipy import stats

from evorl_deap.experiments import claims, readings
from evorl_deap.experiments.claims import claim_rows, write_claims_table
from evorl_deap.experiments.readings import HOLM_MARK, effect_trend, holm
from evorl_deap.experiments.results import Cell, Run, load_runs, pool
from evorl_deap.experiments.stratified import van_elteren
from evorl_deap.experiments.verdict_figures import OUTCOME_COLORS, plot_claims

from .conftest import share_of_colour, tiny

GRID = {"envs": {"CartPole-v0": [0.0, 0.1, 0.3]},
        "tables": [{"name": "table1", "title": "t1", "methods": ["ea", "q", "eq"]},
                   {"name": "table2", "title": "t2", "methods": ["dqn", "edqn"]}]}


def _cell(method: str, share: float, values, preset: str = "paper",
          instinct=None) -> Cell:
    instinct = instinct if instinct is not None else [0.0] * len(values)
    runs = [Run(Path("."), tiny(method=method, rewardless=share, seed=i),
                {"final_best": v, "final_rescored": v, "best_instinct_ratio": b,
                 "final_instinct_ratio": b}, [])
            for i, (v, b) in enumerate(zip(values, instinct))]
    return Cell(preset, "CartPole-v0", method, share, runs)


def _cells(*cells: Cell) -> dict[tuple, Cell]:
    return {(c.preset, c.env_id, c.method, c.rewardless): c for c in cells}


LOW, HIGH = [10.0, 11.0, 12.0, 13.0, 14.0], [20.0, 21.0, 22.0, 23.0, 24.0]
MIXED = [10.0, 21.0, 12.0, 23.0, 14.0]


def _row(rows, method, claim, b_preset="paper"):
    [row] = [r for r in rows if (r["method"], r["claim"]) == (method, claim)
             and (claim == 3 or r["b_preset"] == b_preset)]
    return row


def test_each_share_reads_ahead_level_or_behind_and_the_row_says_where():
    """Five trials each, every Evo-RL trial above (or below) every baseline trial: p = 0.008."""
    cells = _cells(_cell("eq", 0.0, MIXED), _cell("q", 0.0, MIXED),
                   _cell("eq", 0.1, LOW), _cell("q", 0.1, HIGH),
                   _cell("eq", 0.3, HIGH), _cell("q", 0.3, LOW),
                   _cell("ea", 0.0, [15.0, 16.0, 17.0, 18.0, 19.0]))
    rows = claim_rows(cells, GRID)
    one = _row(rows, "eq", 1)
    assert one["shares"] == [0.0, 0.1, 0.3] and one["against"] == "q"
    assert one["outcomes"] == ["level", "behind", "ahead"]
    assert one["verdict"] == "mixed: ahead at 30%, behind at 10% (3 of 3 shares tested)"
    two = _row(rows, "eq", 2)
    assert two["against"] == "ea" and two["outcomes"] == ["level", "behind", "ahead"]


@pytest.mark.parametrize(("outcomes", "verdict"), [
    (["ahead", "ahead", "ahead"], "holds (3 of 3 shares tested)"),
    (["level", "ahead", "not run"], "holds at 10% (2 of 3 shares tested)"),
    (["level", "level", "level"], "fails (3 of 3 shares tested)"),
    (["behind", "level", "n < 2"], "reversed at 0% (2 of 3 shares tested)"),
    (["not run", "n < 2", "not run"], "not tested"),
])
def test_the_verdict_over_a_rows_outcomes(outcomes, verdict):
    values = {"ahead": (HIGH, LOW), "behind": (LOW, HIGH), "level": (MIXED, MIXED),
              "n < 2": ([20.0], LOW)}
    cells = {}
    for share, outcome in zip((0.0, 0.1, 0.3), outcomes):
        if outcome != "not run":
            a, b = values[outcome]
            cells |= _cells(_cell("eq", share, a), _cell("q", share, b))
    row = _row(claim_rows(cells, GRID, complete=["paper"]), "eq", 1)
    assert row["outcomes"] == outcomes
    assert row["verdict"] == verdict


def test_every_rl_only_baseline_makes_a_row_and_ea_only_is_borrowed():
    """Claim 1 meets the zoo's DQN too; a preset without EA-only runs borrows another's."""
    cells = _cells(_cell("edqn", 0.0, HIGH), _cell("dqn", 0.0, LOW),
                   _cell("dqn", 0.0, HIGH, preset="paper/zoo"),
                   _cell("ea", 0.0, LOW, preset="lineage"))
    rows = claim_rows(cells, GRID)
    assert _row(rows, "edqn", 1)["outcomes"] == ["ahead"]
    assert _row(rows, "edqn", 1, "paper/zoo")["outcomes"] == ["level"]
    ea = _row(rows, "edqn", 2, "lineage")
    assert ea["against"] == "ea" and ea["outcomes"] == ["ahead"]
    assert not [r for r in rows if r["preset"] == "paper/zoo"]  # a baseline, not a row


def test_a_complete_preset_lists_every_share_and_method_of_the_grid():
    cells = _cells(_cell("eq", 0.1, HIGH), _cell("q", 0.1, LOW))
    rows = claim_rows(cells, GRID, complete=["paper"])
    assert {(r["method"], r["claim"]) for r in rows} == {
        (m, c) for m in ("eq", "edqn") for c in (1, 2, 3)}
    assert all(r["shares"] == [0.0, 0.1, 0.3] for r in rows)
    assert _row(rows, "eq", 1)["outcomes"] == ["not run", "ahead", "not run"]
    assert _row(rows, "edqn", 1)["verdict"] == "not tested"
    assert _row(rows, "edqn", 3) == {**_row(rows, "edqn", 3),
                                     "outcomes": ["not run"] * 3, "verdict": "n/a"}
    with pytest.raises(ValueError, match="complete must name presets"):
        claim_rows(cells, GRID, complete=["nope"])


def test_claim_3_reads_spearmans_rho_of_both_readings():
    cells = _cells(_cell("eq", 0.0, HIGH, instinct=[0.1, 0.2, 0.1, 0.2, 0.1]),
                   _cell("eq", 0.1, HIGH, instinct=[0.3, 0.4, 0.3, 0.4, 0.3]),
                   _cell("eq", 0.3, HIGH, instinct=[0.6, 0.7, 0.6, 0.7, 0.6]))
    row = _row(claim_rows(cells, GRID), "eq", 3)
    assert row["outcomes"] == ["0.14 / 0.14", "0.34 / 0.34", "0.64 / 0.64"]
    assert row["verdict"].startswith("best agent: holds † (rho +0.9")  # two tests: Holm keeps it
    falling = _cells(*(_cell("eq", s, HIGH, instinct=[1 - s - 0.01 * i for i in range(5)])
                       for s in (0.0, 0.1, 0.3)))
    assert "reversed † (rho -" in _row(claim_rows(falling, GRID), "eq", 3)["verdict"]


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(-200, 0), min_size=2, max_size=8),
       st.lists(st.integers(-200, 0), min_size=2, max_size=8))
def test_an_outcome_is_scipys_two_sided_test_and_its_direction(a, b):
    cells = _cells(_cell("eq", 0.1, [float(v) for v in a]),
                   _cell("q", 0.1, [float(v) for v in b]))
    [outcome] = _row(claim_rows(cells, GRID), "eq", 1)["outcomes"]
    res = stats.mannwhitneyu(a, b, alternative="two-sided")
    if not res.pvalue < 0.05:
        assert outcome == "level"
    else:
        assert outcome == ("ahead" if res.statistic > len(a) * len(b) / 2 else "behind")


def test_the_written_table_of_real_runs(two_cell_runs, tmp_path):
    """Real tiny runs: one display line per row, a column per share, and the long CSV holds a
    line per row and share; no Evo-RL cell and nothing complete: no files."""
    cells = pool(load_runs([two_cell_runs]))
    rows = claim_rows(cells)
    written = write_claims_table(rows, tmp_path / "claims")
    assert set(written) == {"claims.md", "claims.csv", "claims_display.csv"}
    with open(tmp_path / "claims" / "claims_display.csv") as f:
        grid = list(csv.reader(f))
    assert grid[0] == ["Preset", "Environment", "Method", "Claim", "Against", "0%", "30%",
                       "Verdict", "All shares", "Effect vs share"]
    assert [line[3] for line in grid[1:]] == ["1: beats RL-only", "2: beats EA-only",
                                              "3: instinct grows with the share"]
    assert [line[-3] for line in grid[1:]] == [r["verdict"] for r in rows]
    assert [line[-2] for line in grid[1:]] == [r["overall"] for r in rows]
    assert all(line[-2].startswith(("ahead", "level", "behind")) for line in grid[1:3])
    assert grid[3][-2] == ""  # claim 3 has no all-shares test
    assert [line[-1] for line in grid[1:]] == ["n/a", "n/a", ""]  # two shares: no trend
    with open(tmp_path / "claims" / "claims.csv") as f:
        long = list(csv.DictReader(f))
    assert len(long) == 3 * 2
    assert {line["outcome"] for line in long if line["claim"] != "3"} <= {"ahead", "level",
                                                                           "behind"}
    text = (tmp_path / "claims" / "claims.md").read_text()
    assert "4 tests of claims 1-2" in text  # 2 shares x (RL-only, EA-only), 2 trials each
    rl_only = {k: c for k, c in cells.items() if k[2] != "eq"}
    assert write_claims_table(claim_rows(rl_only), tmp_path / "none") == {}



def test_the_claims_figure_colours_each_square_by_its_outcome(tmp_path):
    """Ahead and level squares make their colours, the all-shares column too (level at 0%,
    ahead at 10%, level over both: two grey squares to one green); with nothing behind, red is
    only the legend's patch (and likewise green); other presets' rows and claim 3 are not
    drawn; no claim 1-2 row, no figure."""
    cells = _cells(_cell("eq", 0.0, MIXED), _cell("q", 0.0, MIXED),
                   _cell("eq", 0.1, HIGH), _cell("q", 0.1, LOW))
    rows = claim_rows(cells, GRID)
    pixels = image.imread(plot_claims(rows, "paper", tmp_path / "a.png"))
    ahead, level, behind = (share_of_colour(pixels, OUTCOME_COLORS[o])
                            for o in ("ahead", "level", "behind"))
    assert _row(rows, "eq", 1)["overall"].startswith("level")
    assert _row(rows, "eq", 1)["overall_outcome"] == "level"
    assert ahead > 0.01 and level > 1.5 * ahead and behind < ahead / 10
    # The figure reads each outcome, not the words the table prints for it.
    reworded = [{**r, "overall": "(reworded)"} for r in rows]
    assert np.array_equal(pixels, image.imread(plot_claims(reworded, "paper", tmp_path / "w.png")))
    flipped = _cells(_cell("eq", 0.1, LOW), _cell("q", 0.1, HIGH))
    pixels = image.imread(plot_claims(claim_rows(flipped, GRID), "paper", tmp_path / "b.png"))
    ahead, behind = (share_of_colour(pixels, OUTCOME_COLORS[o]) for o in ("ahead", "behind"))
    assert behind > 0.02 and ahead < behind / 10
    assert plot_claims(rows, "lineage", tmp_path / "c.png") is None
    assert plot_claims([r for r in rows if r["claim"] == 3], "paper", tmp_path / "d.png") is None


def test_a_rising_effect_reads_rises_and_untested_shares_are_left_out():
    """Evo-RL's lead over Q-learning grows share by share; a share without a baseline run is
    not part of the trend."""
    grid = {"envs": {"CartPole-v0": [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6]},
            "tables": GRID["tables"]}
    cells = {}
    for k, share in enumerate((0.0, 0.1, 0.2, 0.3, 0.4, 0.5)):
        cells |= _cells(_cell("eq", share, [v + 2 * k for v in MIXED]),
                        _cell("q", share, MIXED))
    cells |= _cells(_cell("eq", 0.6, LOW))
    row = _row(claim_rows(cells, grid), "eq", 1)
    assert row["trend_rho"] > 0.9 and row["trend_p"] < 0.05
    assert row["trend"].startswith("rises † (rho +") and row["trend"].endswith("; 6 shares)")
    assert effect_trend([0.0, 0.1], [0.1, 0.5]) == (None, None, 2)


def test_a_reading_is_marked_where_holm_keeps_it_over_the_tables_tests(tmp_path):
    """Four trials a side: a complete separation has exact p = 2/70 = 0.029 at its share, and
    the all-shares test of that one share reads its normal p (0.021). The two are the family:
    Holm makes both 0.042 and both keep the mark. At two such shares the per-share tests rise
    to 0.057 and lose it, while the all-shares test, now pooling twice the trials, keeps it:
    the claim stands for the shares together where no share's test stands alone."""
    low, high = LOW[:4], HIGH[:4]
    one = _cells(_cell("eq", 0.1, high), _cell("q", 0.1, low))
    row = _row(claim_rows(one, GRID), "eq", 1)
    z, p_all = van_elteren([(high, low)])
    assert row["outcomes"] == ["ahead"] and row["p"] == [pytest.approx(2 / 70, abs=1e-6)]
    assert row["overall_z"] == pytest.approx(z) and z > 0
    per_share, overall = holm([2 / 70, p_all])
    assert row["p_holm"] == [pytest.approx(per_share, abs=1e-5)] and per_share < 0.05
    assert row["overall_p_holm"] == pytest.approx(overall, abs=1e-5)
    written = write_claims_table(claim_rows(one, GRID), tmp_path / "one")
    with open(written["claims_display.csv"]) as f:
        [_, line, *_] = list(csv.reader(f))
    assert line[5] == f"ahead {HOLM_MARK}" and line[-2].startswith(f"ahead {HOLM_MARK}")
    assert "2 have p < 0.05; 2 of them stay under it" in written["claims.md"].read_text()
    two = _cells(*(c for s in (0.1, 0.3) for c in (_cell("eq", s, high), _cell("q", s, low))))
    rows = claim_rows(two, GRID)
    row = _row(rows, "eq", 1)
    assert row["outcomes"] == ["ahead", "ahead"] and row["verdict"].startswith("holds")
    _, p_all = van_elteren([(high, low)] * 2)
    first, second, overall = holm([2 / 70, 2 / 70, p_all])
    assert row["p_holm"] == [pytest.approx(first, abs=1e-5)] * 2 and first == second > 0.05
    assert row["overall_p_holm"] == pytest.approx(overall, abs=1e-5) and overall < 0.05
    written = write_claims_table(rows, tmp_path / "two")
    with open(written["claims_display.csv"]) as f:
        [_, line, *_] = list(csv.reader(f))
    assert line[5:7] == ["ahead", "ahead"] and line[-2].startswith(f"ahead {HOLM_MARK}")
    text = written["claims.md"].read_text()
    assert "of all 3 tests the table reads" in text and "1 of them stay under it" in text
    with open(written["claims.csv"]) as f:
        long = [line for line in csv.DictReader(f) if line["claim"] == "1"]
    assert [float(line["p_holm"]) for line in long] == [pytest.approx(first, abs=1e-5)] * 2
    assert [float(line["overall_p_holm"]) for line in long] == [
        pytest.approx(overall, abs=1e-5)] * 2


def test_the_readings_the_claims_table_has_always_exported_are_the_same_objects():
    for name in ("ALPHA", "EXACT_SHARES", "HOLM_MARK", "effect_trend", "holm"):
        assert getattr(claims, name) is getattr(readings, name)
