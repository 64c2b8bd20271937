"""The paper's three claims as one table: where each holds, per env, Evo-RL method and baseline.

The paper claims (1) that Evo-RL beats RL-only as rewardless states grow, (2) that it beats
EA-only, and (3) that the instinct's share of an agent's actions grows with the rewardless share.
The significance table (:func:`~evorl_deap.experiments.tables.significance`) and the instinct
table (:func:`~evorl_deap.experiments.instinct.instinct_trend`) hold the tests. This table reads
them as verdicts, so a reader need not: one row per (preset, env, Evo-RL method, claim,
baseline) and a column per share of the grid.

* Claims 1 and 2, per share: ``ahead`` (Evo-RL's re-scored values above the baseline's, two-sided
  Mann-Whitney U p < 0.05, positive effect), ``behind`` (the same, negative effect), ``level``
  (p >= 0.05), ``n < 2`` (too few trials to test) or ``not run`` (a cell with no finished run).
  Claim 1 meets every RL-only baseline the runs hold (its own preset's and, e.g., the zoo's):
  a claim should survive the strongest. The row's verdict is ``holds`` (ahead at every share
  tested), ``holds at ...`` (ahead at some, behind at none), ``fails`` (level at every share
  tested), ``reversed at ...`` (behind at some, ahead at none), ``mixed`` (both) or ``not
  tested``.
* Claims 1 and 2, over the shares: does Evo-RL's edge grow with the share? Spearman's rho of
  the per-share effect size (the tests' rank-biserial r) against the share, with an exact
  two-sided p (every ordering of the effects; a grid has 4-6 shares, too few for rho's usual
  approximation). Claim 1's "as rewardless states grow" is an effect that ``rises``.
* Claim 3, per share: the mean instinct ratio of the final best agents / of the last
  generation's population. Its verdict reads Spearman's rho of each against the share:
  ``holds`` (rho > 0, p < 0.05), ``reversed`` (rho < 0, p < 0.05), ``fails`` (p >= 0.05) or
  ``n/a`` (not computable).

Every p is one test, uncorrected; the legend counts the tests, so a reader can see how many
``ahead`` or ``behind`` verdicts chance alone would give (one in twenty).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from evorl_deap.experiments.instinct import instinct_trend
from evorl_deap.experiments.results import Cell
from evorl_deap.experiments.spec import EVO_METHODS, METHOD_LABELS, load_grid
from evorl_deap.experiments.tables import (
    _display_csv,
    _markdown,
    _write_files,
    check_complete,
    row_keys,
    significance,
)

__all__ = ["CLAIMS", "EXACT_SHARES", "against_text", "claim_rows", "effect_trend",
           "write_claims_table"]

#: The claims, in the table's words.
CLAIMS = {1: "1: beats RL-only", 2: "2: beats EA-only", 3: "3: instinct grows with the share"}

ALPHA = 0.05


def _outcome(test: dict[str, Any] | None) -> str:
    if test is None:
        return "not run"
    if test["p"] is None:
        return "level" if min(test["n_a"], test["n_b"]) >= 2 else "n < 2"
    if not test["significant"]:
        return "level"
    return "ahead" if test["effect_r"] > 0 else "behind"


#: Up to this many shares, a trend's p is exact (every ordering of the effects enumerated).
EXACT_SHARES = 8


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


def _trend_text(rho: float | None, p: float | None, n: int) -> str:
    if rho is None:
        return "n/a" if n < 3 else f"none (one effect at {n} shares)"
    word = "no trend" if p >= ALPHA else ("rises" if rho > 0 else "falls")
    approx = "" if n <= EXACT_SHARES else ", asymptotic"
    return f"{word} (rho {rho:+.2f}, p = {p:.3f}{approx}; {n} shares)"


def _shares_text(shares: list[float]) -> str:
    return ", ".join(f"{s:.0%}" for s in shares)


def _verdict(outcomes: dict[float, str]) -> str:
    """The row's verdict over its shares' outcomes."""
    ahead = [s for s, o in outcomes.items() if o == "ahead"]
    behind = [s for s, o in outcomes.items() if o == "behind"]
    tested = [s for s, o in outcomes.items() if o in ("ahead", "behind", "level")]
    of = f"{len(tested)} of {len(outcomes)} shares tested"
    if not tested:
        return "not tested"
    if ahead and behind:
        return f"mixed: ahead at {_shares_text(ahead)}, behind at {_shares_text(behind)} ({of})"
    if behind:
        return f"reversed at {_shares_text(behind)} ({of})"
    if len(ahead) == len(tested):
        return f"holds ({of})"
    if ahead:
        return f"holds at {_shares_text(ahead)} ({of})"
    return f"fails ({of})"


def _trend_verdict(rho: float | None, p: float | None) -> str:
    if rho is None:
        return "n/a"
    word = "fails" if p >= ALPHA else ("holds" if rho > 0 else "reversed")
    return f"{word} (rho {rho:+.2f}, p = {p:.3f})"


def _instinct_outcomes(trend: dict[str, Any] | None, shares: list[float]) -> dict[str, Any]:
    """Claim 3's outcomes per share and verdict, from an :func:`instinct_trend` row."""
    if trend is None:
        return {"outcomes": ["not run"] * len(shares), "p": [None] * len(shares),
                "verdict": "n/a"}
    ran = {s: (b, p) for s, b, p in zip(trend["shares"], trend["best_mean"],
                                         trend["population_mean"])}
    best = _trend_verdict(trend["best_rho"], trend["best_p"])
    population = _trend_verdict(trend["population_rho"], trend["population_p"])
    return {"outcomes": [f"{ran[s][0]:.2f} / {ran[s][1]:.2f}" if s in ran else "not run"
                         for s in shares],
            "p": [None] * len(shares),
            "verdict": f"best agent: {best}; population: {population}"}


def _evo_methods(cells: dict[tuple, Cell], preset: str, env_id: str, grid: dict[str, Any],
                 complete: Sequence[str]) -> list[str]:
    present = {m for (p, e, m, _) in cells if (p, e) == (preset, env_id)}
    if preset in complete:
        present |= {m for spec in grid.get("tables", []) for m in spec["methods"]}
    return [m for m in EVO_METHODS if m in present]


def claim_rows(cells: dict[tuple, Cell], grid: dict[str, Any] | None = None,
               complete: Sequence[str] = ()) -> list[dict[str, Any]]:
    """One row per (preset, env, Evo-RL method, claim, baseline).

    Each row holds ``preset``, ``env_id``, ``method``, ``claim`` (1, 2 or 3), ``against`` (the
    baseline method; ``None`` for claim 3) and ``b_preset`` (the baseline's preset or
    settings), ``shares`` and, per share, ``outcomes`` (claims 1-2: ``ahead`` / ``level`` /
    ``behind`` / ``n < 2`` / ``not run``; claim 3: the best agents' and the population's mean
    instinct ratio, or ``not run``), ``p`` (claims 1-2: the test's two-sided p, ``None`` where
    none was computed; claim 3: ``None``), the row's ``verdict`` and, for claims 1-2, the
    effect's trend over the shares: ``trend_rho`` / ``trend_p``, Spearman's rho of the
    per-share rank-biserial effect size against the share and its two-sided p (exact up to
    :data:`EXACT_SHARES` shares), and ``trend`` in words (``rises`` / ``falls`` at p < 0.05,
    else ``no trend``; claim 1's "as rewardless states grow" is a rising effect). The shares
    are every share a cell of the (preset, env) ran at and, for presets in ``complete``, every
    share of ``grid`` (default: the paper's).
    """
    complete = check_complete(complete)
    grid = load_grid() if grid is None else grid
    tests = {(r["preset"], r["env_id"], r["rewardless"], r["comparison"], r["b_preset"]): r
             for r in significance(cells)}
    trends = {(r["preset"], r["env_id"], r["method"]): r for r in instinct_trend(cells)}
    shares_of: dict[tuple[str, str], list[float]] = {}
    for preset, env_id, share in row_keys(cells, grid, complete):
        shares_of.setdefault((preset, env_id), []).append(share)
    rows = []
    for (preset, env_id), shares in shares_of.items():
        for evo in _evo_methods(cells, preset, env_id, grid, complete):
            rl = EVO_METHODS[evo]
            others = sorted({p for (p, e, m, _) in cells if (e, m) == (env_id, rl)} - {preset})
            ea = [p for p in [preset, *sorted({k[0] for k in cells})]
                  if any(k[:3] == (p, env_id, "ea") for k in cells)]
            base = {"preset": preset, "env_id": env_id, "method": evo, "shares": shares}
            for claim, against, b_preset in ([(1, rl, p) for p in [preset, *others]]
                                             + [(2, "ea", (ea or [preset])[0])]):
                found = [tests.get((preset, env_id, s, f"{evo} vs {against}", b_preset))
                         for s in shares]
                outcomes = {s: _outcome(test) for s, test in zip(shares, found)}
                rho, p, spanned = effect_trend(shares, [test and test["effect_r"]
                                                         for test in found])
                rows.append({**base, "claim": claim, "against": against, "b_preset": b_preset,
                             "outcomes": [outcomes[s] for s in shares],
                             "p": [test and test["p"] for test in found],
                             "trend_rho": rho, "trend_p": p,
                             "trend": _trend_text(rho, p, spanned),
                             "verdict": _verdict(outcomes)})
            trend = trends.get((preset, env_id, evo))
            rows.append({**base, "claim": 3, "against": None, "b_preset": None,
                         "trend_rho": None, "trend_p": None, "trend": "",
                         **_instinct_outcomes(trend, shares)})
    return rows


def against_text(row: dict[str, Any]) -> str:
    """What a :func:`claim_rows` row is tested against, as the table names it: ``DQN``,
    ``DQN (paper/zoo)``, ``EA-only (lineage preset)``, ``the share`` (claim 3)."""
    if row["claim"] == 3:
        return "the share"
    text = METHOD_LABELS[row["against"]]
    if row["b_preset"] == row["preset"]:
        return text
    return f"{text} ({row['b_preset']})" if "/" in row["b_preset"] else \
        f"{text} ({row['b_preset']} preset)"


def write_claims_table(rows: list[dict[str, Any]], out: str | Path) -> dict[str, Path]:
    """Write the :func:`claim_rows` ``rows`` as ``claims.md`` / ``claims.csv`` /
    ``claims_display.csv`` into ``out`` (nothing where there are no rows: no Evo-RL cell has
    finished and no preset is ``complete``).

    ``claims.csv`` has one line per row and share: its outcome and p, the row's verdict and
    its effect's trend (``trend_rho``, ``trend_p``).

    :returns: ``{name: path}`` of the files written.
    """
    if not rows:
        return {}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    shares = sorted({s for r in rows for s in r["shares"]})
    display = [["Preset", "Environment", "Method", "Claim", "Against",
                *[f"{s:.0%}" for s in shares], "Verdict", "Effect vs share"]]
    long = [["preset", "env_id", "method", "claim", "against", "b_preset", "rewardless",
             "outcome", "p", "verdict", "trend_rho", "trend_p"]]
    for r in rows:
        by_share = dict(zip(r["shares"], r["outcomes"]))
        display.append([r["preset"], r["env_id"], METHOD_LABELS[r["method"]], CLAIMS[r["claim"]],
                        against_text(r), *[by_share.get(s, "n/a") for s in shares],
                        r["verdict"], r["trend"]])
        long += [[r["preset"], r["env_id"], r["method"], r["claim"], r["against"] or "",
                  r["b_preset"] or "", s, o, "" if p is None else p, r["verdict"],
                  "" if r["trend_rho"] is None else r["trend_rho"],
                  "" if r["trend_p"] is None else r["trend_p"]]
                 for s, o, p in zip(r["shares"], r["outcomes"], r["p"])]
    tests = sum(o in ("ahead", "behind", "level") for r in rows if r["claim"] != 3
                for o in r["outcomes"])
    legend = (f"Claims 1-2, per share: Evo-RL's re-scored final values against the baseline's, "
              f"two-sided Mann-Whitney U: ahead / behind (p < {ALPHA}), level, `n < 2` (too few "
              f"trials to test), `not run`, or `n/a` (not a share of the env's grid). Claim 3, "
              f"per share: the instinct ratio of the final best agents / of the last "
              f"generation's population (mean over trials); its verdict is Spearman's rho of "
              f"each against the share over every trial. Effect vs share: Spearman's rho of the "
              f"per-share effect size (rank-biserial r) against the share, exact two-sided p; "
              f"claim 1's \"as rewardless states grow\" is a rising effect. The {tests} tests "
              f"of claims 1-2 here are uncorrected: if Evo-RL and its baselines did not differ "
              f"anywhere, chance alone would make about {tests * ALPHA:.0f} of them read ahead "
              f"or behind.")
    md = _markdown("The paper's three claims, share by share", display, legend)
    files = {"claims.md": md, "claims.csv": _display_csv(long),
             "claims_display.csv": _display_csv(display)}
    return _write_files(out, files)
