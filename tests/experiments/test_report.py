"""Tables and figures from two tiny cells (evorl_deap/experiments/{results,tables,report})."""

from __future__ import annotations

import csv
import math
import shutil

import numpy as np
import pytest
from matplotlib import image
from scipy import stats

from evorl_deap.experiments import folder as fs
from evorl_deap.experiments.report import write_report
from evorl_deap.experiments.results import Cell, Run, load_runs, pool, sem
from evorl_deap.experiments.runner import run_one
from evorl_deap.experiments.tables import (
    format_cell,
    format_paper,
    format_rescored,
    paper_cell,
    rank_biserial,
    write_tables,
)

from .conftest import tiny


@pytest.fixture(scope="module")
def report(two_cell_runs, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    return out, write_report([two_cell_runs], out)


def _finals(root, method, share, key="final_best"):
    return [fs.read_summary(root / f"CartPole-v0-{method}-r{share:02d}-paper-s{s}")[key]
            for s in (0, 1)]


def test_every_file_is_written_and_pngs_decode(report):
    out, written = report
    expected = {"table1.md", "table1.csv", "table1_display.csv", "significance.md",
                "significance.csv", "significance_display.csv", "report.md",
                "instinct.md", "instinct.csv", "instinct_display.csv",
                "claims.md", "claims.csv", "claims_display.csv", "claims_paper.png",
                "agreement.md", "agreement.csv", "agreement_display.csv", "agreement.png",
                "solvers_paper.png", "shifts_paper.png", "convergence_paper_CartPole-v0.png",
                "ea_only_paper.png",
                "instinct_ratio_paper.png", "mask_CartPole-v0.png",
                "coverage_CartPole-v0.png", "tree_CartPole-v0.txt", "tree_CartPole-v0.png"}
    assert set(written) == expected
    for name in expected:
        assert (out / name).stat().st_size > 0
        if name.endswith(".png"):
            pixels = image.imread(out / name)
            assert pixels.ndim == 3 and pixels.shape[0] > 100 and pixels.std() > 0
    assert "table2.md" not in written  # no PPO / DQN runs


def test_table_cells_hold_mean_sem_and_solved(report, two_cell_runs):
    out, _ = report
    with open(out / "table1.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(r["rewardless"], r["method"]) for r in rows] == [
        ("0.0", "ea"), ("0.0", "q"), ("0.0", "eq"), ("0.3", "ea"), ("0.3", "q"), ("0.3", "eq")]
    for row in rows:
        share = 0 if row["method"] == "ea" else round(float(row["rewardless"]) * 100)
        finals = _finals(two_cell_runs, row["method"], share)
        assert int(row["n"]) == 2
        assert math.isclose(float(row["mean"]), np.mean(finals), abs_tol=1e-4)
        assert math.isclose(float(row["sem"]), np.std(finals, ddof=1) / math.sqrt(2),
                            abs_tol=1e-4)
        assert row["solved"] == "False"  # tiny runs never reach 195
        want_sem = np.std(finals, ddof=1) / math.sqrt(2)
        assert row["cell"] == f"{np.mean(finals):.1f} ± {want_sem:.1f} ✗"
        rescored = _finals(two_cell_runs, row["method"], share, "final_rescored")
        assert math.isclose(float(row["rescored_mean"]), np.mean(rescored), abs_tol=1e-4)
        assert math.isclose(float(row["rescored_sem"]),
                            np.std(rescored, ddof=1) / math.sqrt(2), abs_tol=1e-4)
        assert row["rescored_missing"] == "0"
        assert row["rescored_cell"] == (f"{np.mean(rescored):.1f} ± "
                                        f"{np.std(rescored, ddof=1) / math.sqrt(2):.1f}")
    md = (out / "table1.md").read_text()
    assert "| EA-only | EA-only (paper) | Q-learning | Q-learning (paper) | eQ-learning | " \
        "eQ-learning (paper) |" in md
    assert md.count("| paper | CartPole-v0 |") == 2
    with open(out / "table1_display.csv") as f:
        display = list(csv.reader(f))
    assert display[0] == ["Preset", "Environment", "Rewardless", "EA-only", "EA-only (paper)",
                          "Q-learning", "Q-learning (paper)", "eQ-learning",
                          "eQ-learning (paper)"]
    assert display[2][:3] == ["paper", "CartPole-v0", "30%"]
    assert display[2][3::2] == [f"{r['cell']} (re-scored {r['rescored_cell']}; 0 of 2 runs "
                                f"solved)" for r in rows[3:]]
    assert {r["runs_solved"] for r in rows} == {"0"}
    # The paper's CartPole-v0 30% cells: EA-only 155.1 ± 17.0, Q 63.9 ± 21.0, eQ 196.2 ± 0.4.
    assert display[2][4::2] == ["155.1 ± 17.0 ✗", "63.9 ± 21.0 ✗", "**196.2** ± 0.4 @ 31,200 ✓"]
    assert "in brackets the re-scored value" in md
    for line in display[1:]:
        assert "| " + " | ".join(line) + " |" in md


def test_significance_is_mann_whitney(report, two_cell_runs):
    out, _ = report
    with open(out / "significance.csv") as f:
        rows = {(r["rewardless"], r["comparison"]): r for r in csv.DictReader(f)}
    assert set(rows) == {("0.0", "eq vs q"), ("0.0", "eq vs ea"), ("0.3", "eq vs q"),
                         ("0.3", "eq vs ea")}
    a = _finals(two_cell_runs, "eq", 30, "final_rescored")
    b = _finals(two_cell_runs, "q", 30, "final_rescored")
    expected = stats.mannwhitneyu(a, b, alternative="two-sided").pvalue
    row = rows[("0.3", "eq vs q")]
    assert math.isclose(float(row["p"]), expected, abs_tol=1e-6)
    assert row["values"] == "re-scored"
    assert math.isclose(float(row["mean_a"]), np.mean(a), abs_tol=1e-4)
    u = stats.mannwhitneyu(a, b, alternative="two-sided").statistic
    assert math.isclose(float(row["effect_r"]), 2 * u / (len(a) * len(b)) - 1, abs_tol=1e-4)
    pairs = np.subtract.outer(np.asarray(a), np.asarray(b))
    assert math.isclose(float(row["shift"]), np.median(pairs), abs_tol=1e-4)
    assert "re-scored final values" in (out / "significance.md").read_text()
    with open(out / "significance_display.csv") as f:
        display = list(csv.reader(f))
    assert display[0][-1] == "Shift A - B (95% CI)"
    assert all(line[-1].startswith(("+", "-")) for line in display[1:])


def test_rank_biserial_spans_minus_one_to_one():
    a, b = [1.0, 2.0, 3.0], [4.0, 5.0]
    lo = stats.mannwhitneyu(a, b, alternative="two-sided").statistic
    hi = stats.mannwhitneyu(b, a, alternative="two-sided").statistic
    assert rank_biserial(lo, 3, 2) == -1.0 and rank_biserial(hi, 2, 3) == 1.0
    assert rank_biserial(3.0, 2, 3) == 0.0


def test_paper_cells_are_the_papers_tables():
    assert format_paper(paper_cell("CartPole-v0", "q", 0.0)) == "**195.3** ± 0.1 @ 910 ✓"
    assert format_paper(paper_cell("Acrobot-v1", "eq", 0.5)) == "**-99.6** ± 2.4 @ 56,700 ✓"
    assert format_paper(paper_cell("MountainCar-v0", "edqn", 0.3)) == "-110.0 ± 1.6 ✗"
    assert paper_cell("CartPole-v0", "ea", 0.5) is None  # the paper's N.A.
    assert paper_cell("MountainCar-v0", "eq", 0.0) is None  # Table 1 has no MountainCar
    assert format_paper(None) == "n/a"


def test_solved_cell_format(two_cell_runs):
    cells = pool(load_runs([two_cell_runs]))
    cell = next(iter(cells.values()))
    for run in cell.runs:  # pretend every trial reached the threshold at its last generation
        run.summary["final_best"] = 200.0
        run.rows[-1]["fitness_max"] = 200.0
    assert cell.solved and cell.solved_at == cell.runs[0].rows[-1]["episodes"]
    assert format_cell(cell) == f"**200.0** ± 0.0 @ {cell.solved_at:,} ✓"
    assert format_cell(None) == "n/a"


def test_sem():
    assert sem([3.0]) == 0.0
    assert math.isclose(sem([1.0, 2.0, 3.0, 4.0]), np.std([1, 2, 3, 4], ddof=1) / 2)


def test_report_states_its_scale(report):
    out, _ = report
    text = (out / "report.md").read_text()
    assert "10 finished runs in 5 cells; trials per cell: 2" in text
    assert "budget per run (training episodes): 12" in text
    assert "4 / 1 / 2" in text
    assert "* preset paper: the paper's evolutionary settings (its Section 5) exactly" in text
    assert "every run trains its whole budget" in text
    assert "on 100 fresh episodes whose seeds no training or selection used" in text
    assert "predate re-scoring" not in text


def _without_rescored(root, tmp_path, keep_seeds=()):
    """A copy of the run folders whose summaries lack the re-scored value (older folders),
    except for the seeds in ``keep_seeds``."""
    copy = tmp_path / "old"
    shutil.copytree(root, copy)
    for folder in copy.iterdir():
        summary = fs.read_summary(folder)
        if summary["seed"] not in keep_seeds:
            for key in ("final_rescored", "final_rescored_sem", "rescore_episodes",
                        "rescore_seed"):
                summary.pop(key)
            fs.write_json(folder / fs.SUMMARY, summary)
    return copy


def test_old_run_folders_report_with_the_last_generation_labelled(two_cell_runs, tmp_path):
    old = _without_rescored(two_cell_runs, tmp_path)
    write_report([old], tmp_path / "report")
    with open(tmp_path / "report" / "significance.csv") as f:
        sig = {(r["rewardless"], r["comparison"]): r for r in csv.DictReader(f)}
    row = sig[("0.3", "eq vs q")]
    assert row["values"] == "last generation (no re-scored values)"
    a, b = _finals(old, "eq", 30), _finals(old, "q", 30)
    assert math.isclose(float(row["p"]),
                        stats.mannwhitneyu(a, b, alternative="two-sided").pvalue, abs_tol=1e-6)
    md = (tmp_path / "report" / "table1.md").read_text()
    assert md.count("(re-scored n/a; 0 of 2 runs solved)") == 6
    text = (tmp_path / "report" / "report.md").read_text()
    assert "10 of 10 runs predate re-scoring" in text


def test_a_cell_with_some_old_trials_marks_its_rescored_value(two_cell_runs, tmp_path):
    cells = pool(load_runs([_without_rescored(two_cell_runs, tmp_path, keep_seeds=(1,))]))
    cell = cells[("paper", "CartPole-v0", "eq", 0.3)]
    assert cell.rescored_missing == 1
    by_seed = {r.config.seed: r.summary for r in cell.runs}
    np.testing.assert_array_equal(cell.rescored, [by_seed[0]["final_best"],
                                                  by_seed[1]["final_rescored"]])
    assert format_rescored(cell).endswith("*")
    assert format_rescored(None) == "n/a"


def test_rl_only_at_n_resolves_to_10_episodes(tmp_path):
    """An RL-only cell solved at its second evaluation reads @ 20, not @ one generation."""
    for seed in (0, 1):
        config = tiny(method="q", infancy_episodes=10, budget=80, seed=seed, preset="paper")
        run_one(config, tmp_path / config.name, progress=False)
    cells = pool(load_runs([tmp_path]))
    (cell,) = cells.values()
    assert [row["episodes"] for row in cell.runs[0].rows] == list(range(10, 81, 10))
    for run in cell.runs:  # pretend both trials reached the threshold at 20 episodes
        for row in run.rows[1:]:
            row["fitness_max"] = 200.0
        run.summary["final_best"] = 200.0
    assert cell.solved and cell.solved_at == 20
    assert " @ 20 ✓" in format_cell(cell)
    write_report([tmp_path], tmp_path / "report")
    text = (tmp_path / "report" / "report.md").read_text()
    assert "* preset paper: the paper's evolutionary settings (its Section 5) exactly, plus " \
           "our RL settings" in text
    assert "RL-only greedy evaluations every 10 training episodes" in text


def test_report_without_finished_runs_is_an_error(tmp_path):
    from evorl_deap.experiments.spec import RunConfig

    fs.write_json(tmp_path / fs.CONFIG, {"run": RunConfig().to_dict()})
    with pytest.raises(fs.FolderError, match="has finished"):
        write_report([tmp_path], tmp_path / "report")


def test_a_one_panel_figure_keeps_its_whole_title(two_cell_runs, tmp_path):
    run = two_cell_runs / "CartPole-v0-eq-r00-paper-s0"
    written = write_report([run], tmp_path)
    pixels = image.imread(written["convergence_paper_CartPole-v0.png"])
    ink = pixels[..., :3].mean(axis=2) < 0.5  # dark pixels: text and lines
    title = ink[: pixels.shape[0] // 8]  # the title band above the panel
    assert title.any()
    assert not title[:, :3].any() and not title[:, -3:].any()  # no letter cut at an edge


def test_a_failing_report_leaves_the_previous_one_untouched(two_cell_runs, tmp_path,
                                                            monkeypatch):
    from evorl_deap.experiments import figures

    out = tmp_path / "rep"
    write_report([two_cell_runs], out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def broken(*args, **kwargs):
        raise RuntimeError("drawing failed")

    monkeypatch.setattr(figures, "plot_coverage", broken)
    with pytest.raises(RuntimeError, match="drawing failed"):
        write_report([two_cell_runs], out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]
    with pytest.raises(RuntimeError):
        write_report([two_cell_runs], tmp_path / "fresh")
    assert not (tmp_path / "fresh").exists()


def test_evo_rl_meets_the_rl_only_cells_of_every_preset(two_cell_runs):
    """The strong-baseline rows: an Evo-RL cell against the RL-only cells of other presets,
    and against another preset's EA-only cell where its own preset has none."""
    from evorl_deap.experiments.results import Cell
    from evorl_deap.experiments.tables import significance

    cells = pool(load_runs([two_cell_runs]))
    for (_, env_id, method, share), cell in list(cells.items()):
        if method in ("q", "eq"):
            cells[("lineage", env_id, method, share)] = Cell("lineage", env_id, method, share,
                                                             cell.runs)
    rows = {(r["preset"], r["rewardless"], r["comparison"], r["b_preset"]): r
            for r in significance(cells)}
    assert set(rows) == {(p, s, c, b) for s in (0.0, 0.3) for p, c, b in [
        ("paper", "eq vs q", "paper"), ("paper", "eq vs q", "lineage"),
        ("paper", "eq vs ea", "paper"), ("lineage", "eq vs q", "lineage"),
        ("lineage", "eq vs q", "paper"), ("lineage", "eq vs ea", "paper")]}
    a = cells[("lineage", "CartPole-v0", "eq", 0.3)].rescored
    b = cells[("paper", "CartPole-v0", "q", 0.3)].rescored
    want = stats.mannwhitneyu(a, b, alternative="two-sided").pvalue
    assert math.isclose(rows[("lineage", 0.3, "eq vs q", "paper")]["p"], want, abs_tol=1e-6)


def test_complete_gives_every_grid_cell_a_row(two_cell_runs, tmp_path):
    """``complete``: each named preset gets a row for every env and share of the grid, in
    every table; a cell without finished runs reads ``not run`` beside the paper's value."""
    grid = {"envs": {"CartPole-v0": [0.0, 0.3], "MountainCar-v0": [0.0, 0.1]},
            "tables": [{"name": "table1", "title": "T1", "methods": ["ea", "q", "eq"]},
                       {"name": "table2", "title": "T2", "methods": ["dqn", "edqn"]}]}
    written = write_report([two_cell_runs], tmp_path / "rep", grid=grid, complete=["paper"])
    assert {"table1.md", "table2.md"} <= set(written)
    with open(tmp_path / "rep" / "table1.csv") as f:
        rows = list(csv.DictReader(f))
    keys = {(r["env_id"], float(r["rewardless"])) for r in rows}
    assert keys == {("CartPole-v0", 0.0), ("CartPole-v0", 0.3), ("MountainCar-v0", 0.0),
                    ("MountainCar-v0", 0.1)}
    mc = [r for r in rows if r["env_id"] == "MountainCar-v0"]
    assert mc and all(r["n"] == "0" and r["mean"] == "" for r in mc)
    with open(tmp_path / "rep" / "table1_display.csv") as f:
        shown = [r for r in csv.reader(f) if r[1] == "MountainCar-v0"]
    assert len(shown) == 2 and all(r[3::2] == ["not run"] * 3 for r in shown)
    run = [r for r in rows if r["env_id"] == "CartPole-v0" and r["method"] == "eq"]
    assert all(int(r["n"]) == 2 for r in run)
    with open(tmp_path / "rep" / "table2.csv") as f:
        assert all(r["n"] == "0" for r in csv.DictReader(f))
    assert "not run" in (tmp_path / "rep" / "table2.md").read_text()
    # Without it the report holds only what ran.
    plain = write_report([two_cell_runs], tmp_path / "plain", grid=grid)
    assert "table2.md" not in plain


def test_complete_names_presets(two_cell_runs, tmp_path):
    with pytest.raises(ValueError, match=r"complete must name presets .*got 'papr'"):
        write_report([two_cell_runs], tmp_path / "rep", complete=["papr"])
    assert not (tmp_path / "rep").exists()


def test_settings_of_their_own_make_rows_only_in_their_own_table(two_cell_runs):
    """The zoo's DQN / PPO cells (``paper/zoo``) are rows of Table 2, not of Table 1, which
    they have no cell of; ``complete`` presets keep every row."""
    from evorl_deap.experiments.results import Cell
    from evorl_deap.experiments.tables import table_rows

    cells = pool(load_runs([two_cell_runs]))
    q = cells[("paper", "CartPole-v0", "q", 0.0)]
    cells[("paper/zoo", "CartPole-v0", "dqn", 0.0)] = Cell("paper/zoo", "CartPole-v0", "dqn",
                                                           0.0, q.runs)
    table1 = {r["preset"] for r in table_rows(cells, ["ea", "q", "eq"])}
    table2 = {r["preset"] for r in table_rows(cells, ["ppo", "eppo", "dqn", "edqn"])}
    assert table1 == {"paper"} and table2 == {"paper/zoo"}
    assert {r["preset"] for r in table_rows(cells, ["ea", "q", "eq"],
                                            complete=["paper", "lineage"])} == {"paper",
                                                                                "lineage"}


@pytest.mark.parametrize(("solved", "threshold", "shown"), [
    ([True, False, True], 195.0, "2 of 3 runs solved"),
    ([False, False, False], 195.0, "0 of 3 runs solved"),
    ([True, True, True], None, "n = 3"),  # no threshold: nothing is solved, the count alone
    ([False], 195.0, "0 of 1 run solved"),
])
def test_a_cell_says_how_many_of_its_trials_end_solved(tmp_path, solved, threshold, shown):
    """Each trial's own ``solved``, counted: a cell's mean can reach the threshold with a run
    below it (the paper's "solved" is the mean's), and the count tells the two apart."""
    runs = [Run(tmp_path, tiny(method="q", rewardless=0.3, seed=i),
                {"final_best": 190.0 + 5 * i, "final_rescored": 190.0, "solved": s,
                 "reward_threshold": threshold}, [{"episodes": 10, "fitness_max": 190.0}])
            for i, s in enumerate(solved)]
    cell = Cell("paper", "CartPole-v0", "q", 0.3, runs)
    assert cell.runs_solved == (None if threshold is None else sum(solved))
    write_tables({("paper", "CartPole-v0", "q", 0.3): cell}, tmp_path / "out")
    with open(tmp_path / "out" / "table1_display.csv") as f:
        [_, line] = list(csv.reader(f))
    assert line[5].endswith(f"; {shown})")
