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
from evorl_deap.experiments.results import load_runs, pool, sem
from evorl_deap.experiments.tables import format_cell


@pytest.fixture(scope="module")
def report(two_cell_runs, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    return out, write_report([two_cell_runs], out)


def _finals(root, method, share):
    return [fs.read_summary(root / f"CartPole-v0-{method}-r{share:02d}-default-s{s}")
            ["final_best"] for s in (0, 1)]


def test_every_file_is_written_and_pngs_decode(report):
    out, written = report
    expected = {"table1.md", "table1.csv", "table1_display.csv", "significance.md",
                "significance.csv", "significance_display.csv", "report.md",
                "convergence_default_CartPole-v0.png", "ea_only_default.png",
                "instinct_ratio_default.png", "mask_CartPole-v0.png",
                "coverage_CartPole-v0.png", "tree_CartPole-v0.txt"}
    if shutil.which("dot"):
        expected.add("tree_CartPole-v0.png")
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
    md = (out / "table1.md").read_text()
    assert "| EA-only | Q-learning | eQ-learning |" in md
    assert md.count("| default | CartPole-v0 |") == 2
    with open(out / "table1_display.csv") as f:
        display = list(csv.reader(f))
    assert display[0] == ["Preset", "Environment", "Rewardless", "EA-only", "Q-learning",
                          "eQ-learning"]
    assert display[2][:3] == ["default", "CartPole-v0", "30%"]
    assert display[2][3:] == [r["cell"] for r in rows[3:]]
    for line in display[1:]:
        assert "| " + " | ".join(line) + " |" in md


def test_significance_is_mann_whitney(report, two_cell_runs):
    out, _ = report
    with open(out / "significance.csv") as f:
        rows = {(r["rewardless"], r["comparison"]): r for r in csv.DictReader(f)}
    assert set(rows) == {("0.0", "eq vs q"), ("0.0", "eq vs ea"), ("0.3", "eq vs q"),
                         ("0.3", "eq vs ea")}
    a, b = _finals(two_cell_runs, "eq", 30), _finals(two_cell_runs, "q", 30)
    expected = stats.mannwhitneyu(a, b, alternative="two-sided").pvalue
    assert math.isclose(float(rows[("0.3", "eq vs q")]["p"]), expected, abs_tol=1e-6)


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


def test_report_without_finished_runs_is_an_error(tmp_path):
    from evorl_deap.experiments.spec import RunConfig

    fs.write_json(tmp_path / fs.CONFIG, {"run": RunConfig().to_dict()})
    with pytest.raises(fs.FolderError, match="has finished"):
        write_report([tmp_path], tmp_path / "report")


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
