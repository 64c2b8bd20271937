"""How a test's p reads as words (evorl_deap/experiments/readings.py): the one rule, Holm's
correction and the exact trend of effects over the shares."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from evorl_deap.experiments.readings import (
    ALPHA,
    HOLM_MARK,
    direction,
    effect_trend,
    holm,
    kept_mark,
)

WORDS = ("level", "ahead", "behind")


@pytest.mark.parametrize(("p", "sign", "word"), [
    (0.5, +1.0, "level"), (0.5, -1.0, "level"),
    (ALPHA, +1.0, "level"),                     # the level itself reads no difference
    (np.nextafter(ALPHA, 0), +1.0, "ahead"), (0.001, -0.2, "behind"),
    (0.001, 0.0, "behind"),                     # no sign above 0 is not "up"
    (0.0, 3.0, "ahead"),
])
def test_a_p_reads_its_direction_only_under_the_level(p, sign, word):
    assert direction(p, sign, WORDS) == word


@pytest.mark.parametrize(("p_holm", "mark"), [
    (None, ""), (0.2, ""), (ALPHA, ""), (0.049, f" {HOLM_MARK}"), (0.0, f" {HOLM_MARK}")])
def test_the_mark_of_a_reading_holm_keeps(p_holm, mark):
    assert kept_mark(p_holm) == mark


@settings(max_examples=30, deadline=None)
@given(st.lists(st.integers(-4, 4), min_size=3, max_size=6))
def test_a_trends_p_is_exact_over_every_ordering_of_the_effects(effects):
    """The exact p equals scipy's exhaustive permutation test of Spearman's rho (ties
    included); rho is scipy's."""
    shares = [0.1 * i for i in range(len(effects))]
    values = [e / 4 for e in effects]
    rho, p, n = effect_trend(shares, values)
    assert n == len(effects)
    if len(set(effects)) < 2:
        assert rho is None and p is None
        return
    want = stats.permutation_test(
        (np.array(values),), lambda y: stats.spearmanr(shares, y).statistic,
        permutation_type="pairings", n_resamples=np.inf)
    assert rho == pytest.approx(want.statistic, abs=1e-4)
    assert p == pytest.approx(want.pvalue, abs=1e-6)


@pytest.mark.parametrize(("raw", "adjusted"), [
    ([0.01, 0.04, 0.03], [0.03, 0.06, 0.06]),  # 3 x 0.01; 2 x 0.03; 1 x 0.04, kept >= 0.06
    ([0.5, 0.001], [0.5, 0.002]),
    ([0.02, 0.02], [0.04, 0.04]),              # ties: the running maximum
    ([0.6, 0.9, 0.7], [1.0, 1.0, 1.0]),        # capped at 1
    ([0.03], [0.03]),                          # one test: nothing to correct
    ([], []),
])
def test_holms_adjusted_p_values(raw, adjusted):
    assert holm(raw) == pytest.approx(adjusted)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=12), st.sampled_from([0.01, 0.05]))
def test_holms_adjusted_p_rejects_what_the_step_down_procedure_rejects(ps, alpha):
    """Holm's procedure: sort the p-values, reject while the i-th smallest (from 0) is under
    alpha / (m - i), stop at the first that is not. The adjusted p is under alpha exactly for
    the rejected, is never below the raw p and keeps the raw order."""
    order = sorted(range(len(ps)), key=lambda i: ps[i])
    rejected = set()
    for rank, i in enumerate(order):
        if not ps[i] < alpha / (len(ps) - rank):
            break
        rejected.add(i)
    adjusted = holm(ps)
    assert {i for i, q in enumerate(adjusted) if q < alpha} == rejected
    assert all(q >= p for p, q in zip(ps, adjusted)) and max(adjusted) <= 1.0
    assert all(adjusted[a] <= adjusted[b] for a, b in zip(order, order[1:]))


@pytest.mark.parametrize("bad", [[0.1, 1.5], [-0.1], [float("nan")], [[0.1, 0.2]]])
def test_holm_refuses_what_is_not_a_list_of_p_values(bad):
    with pytest.raises(ValueError, match="p-values must be a list of numbers in"):
        holm(bad)
