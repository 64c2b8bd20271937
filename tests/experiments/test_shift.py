"""The Hodges-Lehmann shift and its interval: against published critical values, brute-force
enumeration and scipy's exact Mann-Whitney test."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from evorl_deap.experiments.shift import hodges_lehmann, interval_rank, u_null_counts

# Two-sided 5% critical values of U (reject when U <= it) from the standard tables; None: no
# test at that level. The interval's order statistic is one more.
CRITICAL_U = [((3, 3), None), ((4, 4), 0), ((5, 5), 2), ((6, 6), 5), ((7, 7), 8),
              ((8, 8), 13), ((10, 10), 23), ((5, 10), 8), ((10, 5), 8), ((3, 6), 1), ((3, 8), 2),
              ((3, 10), 3)]


@pytest.mark.parametrize(("sizes", "critical"), CRITICAL_U)
def test_the_interval_rank_is_one_past_the_tables_critical_u(sizes, critical):
    k, confidence = interval_rank(*sizes)
    assert k == (0 if critical is None else critical + 1)
    assert confidence >= 0.95 if k else confidence == 1.0


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 6), st.integers(0, 6))
def test_u_null_counts_match_every_ordering(n_a, n_b):
    counts = [0] * (n_a * n_b + 1)
    for places in itertools.combinations(range(n_a + n_b), n_a):
        # A's values at ``places`` of the merged order: U counts the B values below each.
        counts[sum(p - i for i, p in enumerate(places))] += 1
    assert list(u_null_counts(n_a, n_b)) == counts


def test_ten_trials_a_side_read_the_24th_and_77th_differences():
    a, b = np.arange(10) * 10.0, np.arange(10) * 10.0 + 3.0
    d = np.sort(np.subtract.outer(a, b).reshape(-1))
    shift = hodges_lehmann(a, b)
    assert (shift.low, shift.high) == (d[23], d[76])
    assert shift.estimate == float(np.median(d)) == -3.0
    assert math.isclose(shift.confidence, 0.95674, abs_tol=1e-5)


distinct = st.lists(st.integers(-10**6, 10**6), min_size=4, max_size=9, unique=True)


@settings(max_examples=60, deadline=None)
@given(distinct, distinct)
def test_the_test_rejects_a_shift_exactly_outside_the_interval(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    shift = hodges_lehmann(a, b)
    d = np.unique(np.subtract.outer(a, b))

    def p(delta):
        return stats.mannwhitneyu(a - delta, b, alternative="two-sided", method="exact").pvalue

    for end, outward in ((shift.low, -1), (shift.high, 1)):
        i = int(np.searchsorted(d, end))
        inside = d[i - outward] if 0 <= i - outward < d.size else end - outward
        beyond = d[i + outward] if 0 <= i + outward < d.size else end + outward
        # Only where no other difference ties with the end (a tie moves U by more than one).
        if np.count_nonzero(np.subtract.outer(a, b) == end) == 1:
            assert p((end + inside) / 2) > 0.05
            assert p((end + beyond) / 2) <= 0.05


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=8),
       st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=8), st.integers(-100, 100))
def test_moving_a_moves_the_shift_and_its_interval_by_as_much(a, b, c):
    before, after = hodges_lehmann(a, b), hodges_lehmann(np.asarray(a) + c, b)
    assert math.isclose(after.estimate, before.estimate + c, abs_tol=1e-6)
    if before.low is not None:
        assert math.isclose(after.low, before.low + c, abs_tol=1e-6)
        assert math.isclose(after.high, before.high + c, abs_tol=1e-6)
    swapped = hodges_lehmann(b, a)
    assert math.isclose(swapped.estimate, -before.estimate, abs_tol=1e-9)


def test_three_trials_a_side_give_an_estimate_and_no_interval():
    shift = hodges_lehmann([1.0, 2.0, 3.0], [0.0, 0.5, 1.0])
    assert (shift.estimate, shift.low, shift.high, shift.confidence) == (1.5, None, None, None)


@pytest.mark.parametrize(("call", "message"), [
    (lambda: hodges_lehmann([], [1.0]), "a must hold at least one value"),
    (lambda: hodges_lehmann([1.0], [float("nan")]), "b must hold finite values"),
    (lambda: interval_rank(5, 5, alpha=1.5), r"alpha must be in \(0, 1\)"),
    (lambda: u_null_counts(-1, 3), "n_a must be an integer >= 0"),
])
def test_bad_input_is_named_in_one_line(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def _row(comparison, share, shift, low, high, significant, b_preset="paper"):
    return {"preset": "paper", "env_id": "Acrobot-v1", "rewardless": share,
            "comparison": comparison, "b_preset": b_preset, "shift": shift,
            "shift_low": low, "shift_high": high, "significant": significant}


def test_the_shifts_figure_draws_a_bar_per_test_in_its_baselines_colour(tmp_path):
    """Q-learning well below eQ-learning and EA-only level with it, at three shares: both
    colours cover more than their legend entries, the third baseline (another preset's
    RL-only, absent) only its legend's; filling the points (p < 0.05) adds to their colour;
    a shift of hundreds does not squash the small bars; another preset, or rows without a
    shift, make no figure."""
    from matplotlib import image

    from evorl_deap.experiments.verdict_figures import SHIFT_COLORS, plot_shifts

    from .conftest import share_of_colour

    def figure(significant, name, scale=1.0):
        rows = [_row("eq vs q", s, 20.0 * scale, 12.0 * scale, 28.0 * scale, significant)
                for s in (0.0, 0.1, 0.2)]
        rows += [_row("eq vs ea", s, -3.0, -12.0, 6.0, False) for s in (0.0, 0.1, 0.2)]
        return image.imread(plot_shifts(rows, "paper", tmp_path / name))

    hollow, filled = figure(False, "a.png"), figure(True, "b.png")
    shares = {k: share_of_colour(hollow, c) for k, c in SHIFT_COLORS.items()}
    assert shares["rl"] > 2 * shares["rl-other"] and shares["ea"] > 2 * shares["rl-other"]
    assert share_of_colour(filled, SHIFT_COLORS["rl"]) > shares["rl"]
    assert share_of_colour(filled, SHIFT_COLORS["ea"]) == pytest.approx(shares["ea"], rel=0.05)
    # A shift of hundreds beside one of a few points: the axis turns logarithmic beyond 10,
    # so the small bars keep most of their length.
    far = figure(False, "e.png", scale=13.0)
    assert share_of_colour(far, SHIFT_COLORS["ea"]) > 0.5 * shares["ea"]
    rows = [_row("eq vs q", 0.0, 1.0, None, None, False)]
    assert plot_shifts(rows, "lineage", tmp_path / "c.png") is None
    assert plot_shifts([{**rows[0], "shift": None}], "paper", tmp_path / "d.png") is None
