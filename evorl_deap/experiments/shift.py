"""How far apart two samples are: the Hodges-Lehmann shift and its confidence interval.

A Mann-Whitney U test says whether two samples differ, not by how much; with 10 trials a
side, "not significant" may mean "level" or "too few trials to tell". The shift answers
that: the Hodges-Lehmann estimate of how far A lies above B is the median of the
``n_a x n_b`` pairwise differences ``a_i - b_j``, and its distribution-free confidence
interval (Moses's) is read off the sorted differences ``d_(1) <= ... <= d_(nm)`` where the
two-sided Mann-Whitney test at level ``alpha`` stops rejecting: ``[d_(k), d_(nm - k + 1)]``
with ``k`` the largest integer such that ``P(U <= k - 1) <= alpha / 2`` under U's exact null
distribution. So a shift ``delta`` inside the interval is one the test on ``a - delta``
against ``b`` does not reject, and one outside it is rejected: an interval that holds 0 is a
"level" verdict, and its width says how large a difference the trials could have hidden.

The exact null distribution assumes no ties; with ties (CartPole-v0's many 200s, Acrobot-v1's
-500s) the interval is approximate. Too few trials for any ``k >= 1`` (3 a side at 95%) give
no interval, only the estimate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np

__all__ = ["Shift", "hodges_lehmann", "interval_rank", "u_null_counts"]


@cache
def u_null_counts(n_a: int, n_b: int) -> tuple[int, ...]:
    """How many of the ``C(n_a + n_b, n_a)`` equally likely orderings of two untied samples
    give each value ``u = 0 .. n_a n_b`` of the Mann-Whitney statistic: the coefficients of
    the Gaussian binomial ``prod_{i=1}^{n_a} (1 - q^(n_b + i)) / (1 - q^i)``."""
    for name, value in (("n_a", n_a), ("n_b", n_b)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ValueError(f"{name} must be an integer >= 0; got {value!r}")
    poly = [1]
    for i in range(1, n_a + 1):
        grown = poly + [0] * (n_b + i)
        for j, c in enumerate(poly):  # times (1 - q^(n_b + i))
            grown[j + n_b + i] -= c
        for j in range(i, len(grown)):  # over (1 - q^i): an exact division
            grown[j] += grown[j - i]
        poly = grown[:len(poly) + n_b]
    return tuple(poly)


def interval_rank(n_a: int, n_b: int, alpha: float = 0.05) -> tuple[int, float]:
    """``(k, confidence)``: the order statistic ``k`` of the interval at level ``alpha``
    (0: no interval this small a sample can give) and the interval's exact coverage,
    ``1 - 2 P(U <= k - 1)``."""
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1); got {alpha!r}")
    counts = u_null_counts(n_a, n_b)
    total = math.comb(n_a + n_b, n_a)
    k, tail = 0, 0
    while k < len(counts) and 2 * (tail + counts[k]) <= alpha * total:
        tail += counts[k]
        k += 1
    return k, 1.0 - 2.0 * tail / total


@dataclass(frozen=True)
class Shift:
    """How far A lies above B (negative: below)."""

    #: The Hodges-Lehmann estimate: the median of the pairwise differences.
    estimate: float
    #: The interval's ends; ``None`` when the samples are too small for one.
    low: float | None
    high: float | None
    #: The interval's exact coverage under no ties (at least ``1 - alpha``); ``None``
    #: without an interval.
    confidence: float | None


def hodges_lehmann(a: Sequence[float], b: Sequence[float], alpha: float = 0.05) -> Shift:
    """The shift of ``a`` over ``b`` and its ``1 - alpha`` interval (see the module
    docstring).

    :raises ValueError: for an empty sample or a value that is not finite.
    """
    arrays = []
    for name, values in (("a", a), ("b", b)):
        x = np.asarray(values, dtype=np.float64).reshape(-1)
        if x.size == 0:
            raise ValueError(f"{name} must hold at least one value")
        if not np.isfinite(x).all():
            raise ValueError(f"{name} must hold finite values; got {values!r}")
        arrays.append(x)
    x, y = arrays
    d = np.sort((x[:, None] - y[None, :]).reshape(-1))
    k, confidence = interval_rank(x.size, y.size, alpha)
    estimate = float(np.median(d)) + 0.0  # + 0.0: no -0.0 for a shift of nothing
    if k == 0:
        return Shift(estimate, None, None, None)
    return Shift(estimate, float(d[k - 1]), float(d[d.size - k]), confidence)
