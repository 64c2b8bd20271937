"""How the report reads a test's p as words, and many tests as one family.

One rule for every verdict of the claims table: a test reads its direction only where its p is
under :data:`ALPHA` (:func:`direction`); Holm's step-down correction (:func:`holm`) says which
of a family of readings stand together; :func:`effect_trend` tests whether per-share effects
grow with the share, exactly where there are few shares.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

__all__ = ["ALPHA", "EXACT_SHARES", "HOLM_MARK", "direction", "effect_trend", "holm",
           "kept_mark"]

#: The level every test of the report reads at (and Holm's family-wise error).
ALPHA = 0.05

#: Marks a reading that stays significant after :func:`holm` over the table's tests.
HOLM_MARK = "†"

#: Up to this many shares, a trend's p is exact (every ordering of the effects enumerated).
EXACT_SHARES = 8


def direction(p: float, sign: float, words: tuple[str, str, str]) -> str:
    """``words`` is (no difference, up, down): the first where ``p >= ALPHA``, else the
    second if ``sign > 0`` and the third otherwise. The claims table's ``level`` / ``ahead``
    / ``behind``, ``no trend`` / ``rises`` / ``falls`` and ``fails`` / ``holds`` /
    ``reversed`` are this rule.
    """
    if p >= ALPHA:
        return words[0]
    return words[1] if sign > 0 else words[2]


def kept_mark(p_holm: float | None) -> str:
    """`` †`` (:data:`HOLM_MARK`) where Holm's adjusted p is under :data:`ALPHA`, else ``""``."""
    return f" {HOLM_MARK}" if p_holm is not None and p_holm < ALPHA else ""


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the order given: the i-th smallest of ``m``
    p-values is multiplied by ``m - i`` (i from 0), each kept at least its predecessor's and
    at most 1. An adjusted p under ``alpha`` rejects exactly the hypotheses Holm's procedure
    rejects at family-wise error ``alpha``, whatever the tests' dependence.
    """
    ps = np.asarray(p_values, dtype=np.float64)
    if ps.ndim != 1 or np.any(~np.isfinite(ps)) or np.any((ps < 0) | (ps > 1)):
        raise ValueError(f"p-values must be a list of numbers in [0, 1], got {list(p_values)}")
    order = np.argsort(ps, kind="stable")
    scaled = ps[order] * (len(ps) - np.arange(len(ps)))
    adjusted = np.empty_like(ps)
    adjusted[order] = np.minimum(np.maximum.accumulate(scaled), 1.0)
    return adjusted.tolist()


def effect_trend(shares: list[float], effects: list[float | None]
                  ) -> tuple[float | None, float | None, int]:
    """Spearman's rho of the per-share effect sizes against the share, its two-sided p and how
    many shares it spans; ``(None, None, n)`` under three shares or with every effect equal.

    With few shares (a grid has 4-6), scipy's t approximation of rho's p is far off (rho +0.94
    at 6 shares: 0.005 where the exact p is 0.017), so up to :data:`EXACT_SHARES` shares the
    p is exact: the share of the orderings of the effects whose rho is at least as far from 0.
    """
    from scipy import stats  # imported on use: slow to import, only reports need it

    pairs = [(s, e) for s, e in zip(shares, effects) if e is not None]
    n = len(pairs)
    if n < 3 or len({e for _, e in pairs}) < 2:
        return None, None, n
    x, y = (np.array(v, dtype=np.float64) for v in zip(*pairs))
    res = stats.spearmanr(x, y)
    rho, p = float(res.statistic), float(res.pvalue)
    if n <= EXACT_SHARES:
        rx, ry = stats.rankdata(x), stats.rankdata(y)
        orderings = ry[np.array(list(itertools.permutations(range(n))))]
        cx = rx - rx.mean()
        cy = orderings - orderings.mean(axis=1, keepdims=True)
        rhos = cy @ cx / np.sqrt((cx @ cx) * (cy * cy).sum(axis=1))
        p = float(np.mean(np.abs(rhos) >= abs(rho) - 1e-12))
    return round(rho, 4), round(p, 6), n

