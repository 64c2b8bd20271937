"""Van Elteren's stratified test: against scipy's Mann-Whitney U at one stratum, the statistic
written out at several, its symmetries, and bad input."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from evorl_deap.experiments.stratified import across_shares, van_elteren

sample = st.lists(st.integers(-5, 5).map(float), min_size=1, max_size=10)


@settings(max_examples=60, deadline=None)
@given(sample, sample)
def test_one_stratum_is_mann_whitneys_normal_approximation(a, b):
    z, p = van_elteren([(a, b)])
    if len(set(a + b)) == 1:  # every value tied: nothing to test
        assert (z, p) == (0.0, 1.0)
        return
    expected = stats.mannwhitneyu(a, b, alternative="two-sided", method="asymptotic",
                                  use_continuity=False).pvalue
    assert p == pytest.approx(expected, abs=1e-9)


def _written_out(strata):
    """Sum over strata of (rank sum - its mean) / (N + 1), over the root of the sum of its
    tie-corrected variances / (N + 1)^2 (scipy's rankdata and tiecorrect)."""
    top, var = 0.0, 0.0
    for a, b in strata:
        n, m = len(a), len(b)
        ranks = stats.rankdata(np.concatenate([a, b]))
        top += (ranks[:n].sum() - n * (n + m + 1) / 2) / (n + m + 1)
        var += n * m * (n + m + 1) / 12 * stats.tiecorrect(ranks) / (n + m + 1) ** 2
    z = top / math.sqrt(var)
    return z, 2 * stats.norm.sf(abs(z))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(sample, sample), min_size=1, max_size=5))
def test_several_strata_match_the_statistic_written_out(strata):
    if all(len(set(a + b)) == 1 for a, b in strata):
        assert van_elteren(strata) == (0.0, 1.0)
        return
    z, p = van_elteren(strata)
    want_z, want_p = _written_out(strata)
    assert z == pytest.approx(want_z, abs=1e-9) and p == pytest.approx(want_p, abs=1e-9)
    # Swapping the samples turns the statistic round; the p stays.
    swapped = van_elteren([(b, a) for a, b in strata])
    assert swapped[0] == pytest.approx(-z, abs=1e-9) and swapped[1] == pytest.approx(p)


def test_pooling_equal_strata_grows_the_evidence_by_the_root_of_their_number():
    a, b = [3.0, 4.0, 5.0, 6.0], [1.0, 2.0, 3.5, 0.0]
    z1, p1 = van_elteren([(a, b)])
    z4, p4 = van_elteren([(a, b)] * 4)
    assert z4 == pytest.approx(2 * z1) and z1 > 0 and p4 < p1


@pytest.mark.parametrize(("strata", "message"), [
    ([], "strata must hold at least one"),
    ([([1.0], [])], "stratum 0 must hold at least one value a side"),
    ([([1.0], [2.0]), ([float("nan")], [1.0])], "stratum 1 must hold finite values"),
    ([(1.0,)], "stratum 0 must be a pair of samples"),
])
def test_bad_strata_are_named_in_one_line(strata, message):
    with pytest.raises(ValueError, match=message):
        van_elteren(strata)


def _cell(values):
    from types import SimpleNamespace

    return SimpleNamespace(n=len(values), rescored=np.asarray(values, dtype=float))


def test_across_shares_pools_against_a_baseline_shared_by_every_share():
    """Each share its own stratum where the baseline differs by share; where one baseline cell
    stands at every share (EA-only's), the shares' trials are pooled against it; missing cells
    and cells of one trial are left out."""
    a1, a2 = _cell([5.0, 6.0, 7.0]), _cell([4.0, 8.0, 9.0])
    b1, b2 = _cell([1.0, 2.0, 6.5]), _cell([3.0, 5.0, 0.0])
    z, p, n = across_shares([(a1, b1), (a2, b2), (None, b1), (_cell([1.0]), b2)])
    assert (z, p) == van_elteren([(a1.rescored, b1.rescored), (a2.rescored, b2.rescored)])
    assert n == 2
    shared = across_shares([(a1, b1), (a2, b1)])
    pooled = van_elteren([(np.concatenate([a1.rescored, a2.rescored]), b1.rescored)])
    assert shared == (*pooled, 2)
    assert across_shares([(a1, None)]) == (None, None, 0)
