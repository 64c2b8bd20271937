"""One test over every share: van Elteren's stratified Wilcoxon-Mann-Whitney test.

The paper's first two claims are about every rewardless share at once ("Evo-RL beats RL-only
as rewardless states grow"), but a test per share reads 10 trials a side at a time, and after
a correction over a hundred such tests only complete separations stand. Van Elteren's test
(1960) pools the shares without mixing them: within each share (a stratum) the two samples
are ranked together, each share's rank sum of A is centred on its null mean, and the shares
are added with weights ``1 / (N_s + 1)`` (``N_s`` the share's trials), which makes it the
locally most powerful rank test when the shift is the same at every share. Its statistic over
its null standard deviation is standard normal under "no share differs", so its two-sided p
comes from the normal distribution (with the usual correction of each share's variance for
ties). With one share it is the Mann-Whitney U test's normal approximation without continuity
correction. A baseline that is one cell at every share (EA-only, which ignores the reward
mask, runs at share 0 only) cannot make strata of its own: strata sharing a sample are not
independent. Under "no share differs" all the values are alike, so the shares' Evo-RL trials
are pooled against it in one stratum (:func:`across_shares`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["across_shares", "van_elteren"]


def _stratum(a: np.ndarray, b: np.ndarray) -> tuple[float, float, int]:
    """A stratum's centred rank sum of ``a``, its null variance (tie-corrected) and ``N``."""
    from scipy import stats  # imported on use: slow to import, only reports need it

    values = np.concatenate([a, b])
    n, m, total = a.size, b.size, a.size + b.size
    ranks = stats.rankdata(values)
    centred = float(ranks[:n].sum()) - n * (total + 1) / 2.0
    _, ties = np.unique(values, return_counts=True)
    correction = float((ties ** 3 - ties).sum()) / (total * (total - 1))
    variance = n * m / 12.0 * ((total + 1) - correction)
    return centred, variance, total


def van_elteren(strata: Sequence[tuple[Sequence[float], Sequence[float]]]
                ) -> tuple[float, float]:
    """``(z, p)`` of van Elteren's test of ``a`` against ``b`` over ``strata`` (pairs of
    samples, each at least one value a side): ``z > 0`` where A tends above B; the two-sided
    ``p``. Strata whose values all tie carry no information (variance 0); where all do,
    ``(0.0, 1.0)``.

    :raises ValueError: for no strata, an empty sample, or a value that is not finite.
    """
    if len(strata) == 0:
        raise ValueError("strata must hold at least one (a, b) pair")
    statistic, variance = 0.0, 0.0
    for i, pair in enumerate(strata):
        try:
            a, b = (np.asarray(x, dtype=np.float64).reshape(-1) for x in pair)
        except (TypeError, ValueError):
            raise ValueError(f"stratum {i} must be a pair of samples; got {pair!r}") from None
        if a.size == 0 or b.size == 0:
            raise ValueError(f"stratum {i} must hold at least one value a side")
        if not (np.isfinite(a).all() and np.isfinite(b).all()):
            raise ValueError(f"stratum {i} must hold finite values; got {pair!r}")
        centred, var, total = _stratum(a, b)
        weight = 1.0 / (total + 1)
        statistic += weight * centred
        variance += weight * weight * var
    if variance <= 0.0:
        return 0.0, 1.0
    z = statistic / math.sqrt(variance)
    return z, math.erfc(abs(z) / math.sqrt(2.0))


def across_shares(pairs: Sequence[tuple]) -> tuple[float | None, float | None, int]:
    """``(z, p, shares)``: :func:`van_elteren` of the cells ``(a, b)`` of each share (objects
    with ``n`` and ``rescored``; ``None`` where a cell is missing), over the shares where
    both have 2+ trials, each a stratum, or, where ``b`` is one and the same cell at every
    such share, ``a``'s trials pooled against it in one; ``(None, None, 0)`` where no share
    has both."""
    pairs = [(a, b) for a, b in pairs if a is not None and b is not None and min(a.n, b.n) >= 2]
    if not pairs:
        return None, None, 0
    strata = [(a.rescored, b.rescored) for a, b in pairs]
    if len(pairs) > 1 and all(b is pairs[0][1] for _, b in pairs):
        strata = [(np.concatenate([a for a, _ in strata]), strata[0][1])]
    z, p = van_elteren(strata)
    return z, p, len(pairs)
