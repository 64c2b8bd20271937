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
* Claims 1 and 2, all shares at once: van Elteren's stratified test
  (:func:`~evorl_deap.experiments.stratified.across_shares`) of Evo-RL against the baseline over
  every share where both have 2+ trials, each share ranked on its own (EA-only, one cell for
  every share, meets the shares' trials pooled): ``ahead`` / ``behind`` (p < 0.05) or
  ``level``, the claim as the paper states it, for every share together.
* Claims 1 and 2, over the shares: does Evo-RL's edge grow with the share? Spearman's rho of
  the per-share effect size (the tests' rank-biserial r) against the share, with an exact
  two-sided p (every ordering of the effects; a grid has 4-6 shares, too few for rho's usual
  approximation). Claim 1's "as rewardless states grow" is an effect that ``rises``.
* Claim 3, per share: the mean instinct ratio of the final best agents / of the last
  generation's population. Its verdict reads Spearman's rho of each against the share:
  ``holds`` (rho > 0, p < 0.05), ``reversed`` (rho < 0, p < 0.05), ``fails`` (p >= 0.05) or
  ``n/a`` (not computable).

Every verdict above reads its test's own p, uncorrected, and the legend counts the tests, so a
reader can see how many ``ahead`` or ``behind`` readings chance alone would give (one in
twenty). The table also holds the family-wise view a reviewer asks of so many tests: Holm's
step-down correction (:func:`~evorl_deap.experiments.readings.holm`) over every test the
table reads (each share's test of claims 1-2, their all-shares tests and effect-vs-share
trends, and claim 3's two trends), and a reading whose adjusted p is still under 0.05 is marked
``†``. Every reading's words follow one rule (:mod:`evorl_deap.experiments.readings`). With 10
trials a side the smallest two-sided p of a share's test is about 0.0002, so over a hundred
tests only near-complete separations keep the mark there; an all-shares test pools the trials
and can go further.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from evorl_deap.experiments.instinct import instinct_trend
from evorl_deap.experiments.readings import (
    ALPHA,
    EXACT_SHARES,
    HOLM_MARK,
    direction,
    effect_trend,
    holm,
    kept_mark,
)
from evorl_deap.experiments.results import Cell
from evorl_deap.experiments.spec import EVO_METHODS, METHOD_LABELS, load_grid
from evorl_deap.experiments.stratified import across_shares
from evorl_deap.experiments.tables import (
    _display_csv,
    _markdown,
    _write_files,
    check_complete,
    lookup,
    row_keys,
    significance,
)

# ALPHA, EXACT_SHARES, HOLM_MARK, effect_trend and holm live in readings; named here too,
# where the table's readers have always imported them.
__all__ = ["ALPHA", "CLAIMS", "EXACT_SHARES", "HOLM_MARK", "OUTCOMES", "against_text",
           "claim_rows", "effect_trend", "holm", "write_claims_table"]

#: The claims, in the table's words.
CLAIMS = {1: "1: beats RL-only", 2: "2: beats EA-only", 3: "3: instinct grows with the share"}

#: A test of claims 1-2 (a share's, or all shares' at once) reads (no difference, Evo-RL
#: above, Evo-RL below) by :func:`~evorl_deap.experiments.readings.direction`.
OUTCOMES = ("level", "ahead", "behind")


def _outcome(test: dict[str, Any] | None) -> str:
    if test is None:
        return "not run"
    if test["p"] is None:
        return "level" if min(test["n_a"], test["n_b"]) >= 2 else "n < 2"
    return direction(test["p"], test["effect_r"], OUTCOMES)


def _trend_text(rho: float | None, p: float | None, n: int, p_holm: float | None) -> str:
    if rho is None:
        return "n/a" if n < 3 else f"none (one effect at {n} shares)"
    word = direction(p, rho, ("no trend", "rises", "falls"))
    approx = "" if n <= EXACT_SHARES else ", asymptotic"
    return f"{word}{kept_mark(p_holm)} (rho {rho:+.2f}, p = {p:.3f}{approx}; {n} shares)"


def _overall_text(r: dict[str, Any]) -> str:
    if r["overall_z"] is None:
        return r["overall_outcome"]
    return (f"{r['overall_outcome']}{kept_mark(r['overall_p_holm'])} (z = {r['overall_z']:+.2f}, "
            f"p {_p_text(r['overall_p'])}; {r['overall_n']} shares)")


def _p_text(p: float) -> str:
    return f"= {p:.4f}" if p >= 1e-4 else "< 0.0001"


def _overall(cells: dict[tuple, Cell], row: dict[str, Any]) -> dict[str, Any]:
    """A claims 1-2 row's all-shares test (:func:`across_shares`) over its shares' cells."""
    z, p, n = across_shares([(lookup(cells, row["preset"], row["env_id"], row["method"], s),
                              lookup(cells, row["b_preset"], row["env_id"], row["against"], s))
                             for s in row["shares"]])
    outcome = "not tested" if z is None else direction(p, z, OUTCOMES)
    return {"overall_z": z, "overall_p": p, "overall_n": n, "overall_outcome": outcome}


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


def _trend_verdict(rho: float | None, p: float | None, p_holm: float | None) -> str:
    if rho is None:
        return "n/a"
    word = direction(p, rho, ("fails", "holds", "reversed"))
    return f"{word}{kept_mark(p_holm)} (rho {rho:+.2f}, p = {p:.3f})"


def _instinct_outcomes(trend: dict[str, Any] | None, shares: list[float]) -> dict[str, Any]:
    """Claim 3's outcomes per share and its two trends, from an :func:`instinct_trend` row."""
    readings = {f"{name}_{key}": None if trend is None else trend[f"{name}_{key}"]
                for name in ("best", "population") for key in ("rho", "p")}
    if trend is None:
        return {"outcomes": ["not run"] * len(shares), "p": [None] * len(shares), **readings}
    ran = {s: (b, p) for s, b, p in zip(trend["shares"], trend["best_mean"],
                                         trend["population_mean"])}
    return {"outcomes": [f"{ran[s][0]:.2f} / {ran[s][1]:.2f}" if s in ran else "not run"
                         for s in shares],
            "p": [None] * len(shares), **readings}


def _family(rows: list[dict[str, Any]]) -> list[tuple[dict[str, Any], str, int | None]]:
    """Where each p the table reads sits in ``rows``: ``(row, key, index in a per-share list
    or None)``, every share's test of claims 1-2, their trends and claim 3's two trends."""
    places: list[tuple[dict[str, Any], str, int | None]] = []
    for r in rows:
        if r["claim"] == 3:
            places += [(r, key, None) for key in ("best_p", "population_p")
                       if r[key] is not None]
            continue
        places += [(r, "p", i) for i, p in enumerate(r["p"]) if p is not None]
        places += [(r, key, None) for key in ("overall_p", "trend_p") if r[key] is not None]
    return places


def _p_at(r: dict[str, Any], key: str, i: int | None, adjusted: bool = False) -> float:
    """The p (or Holm's adjusted p) at a :func:`_family` place."""
    name = ("p_holm" if i is not None else f"{key}_holm") if adjusted else key
    return r[name] if i is None else r[name][i]


def _correct(rows: list[dict[str, Any]]) -> None:
    """Give each row Holm's adjusted p beside each raw one (``p_holm``, ``trend_p_holm``,
    ``best_p_holm``, ``population_p_holm``; ``None`` where the raw is) over the family of
    :func:`_family`."""
    places = _family(rows)
    for r in rows:
        r["p_holm"] = [None] * len(r["p"])
        for key in ("overall_p", "trend_p", "best_p", "population_p"):
            if key in r:
                r[f"{key}_holm"] = None
    raw = [_p_at(r, key, i) for r, key, i in places]
    for (r, key, i), adjusted in zip(places, holm(raw)):
        if i is None:
            r[f"{key}_holm"] = adjusted
        else:
            r["p_holm"][i] = adjusted


def _texts(r: dict[str, Any]) -> dict[str, str]:
    """A corrected row's ``verdict``, ``overall`` (all-shares test), ``trend`` in words."""
    if r["claim"] == 3:
        if all(o == "not run" for o in r["outcomes"]):
            return {"verdict": "n/a", "overall": "", "trend": ""}
        best = _trend_verdict(r["best_rho"], r["best_p"], r["best_p_holm"])
        population = _trend_verdict(r["population_rho"], r["population_p"],
                                    r["population_p_holm"])
        return {"verdict": f"best agent: {best}; population: {population}", "overall": "",
                "trend": ""}
    return {"verdict": _verdict(dict(zip(r["shares"], r["outcomes"]))),
            "overall": _overall_text(r),
            "trend": _trend_text(r["trend_rho"], r["trend_p"], r["trend_n"], r["trend_p_holm"])}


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
    :data:`EXACT_SHARES` shares), ``trend_n`` the shares it spans, and ``trend`` in words
    (``rises`` / ``falls`` at p < 0.05, else ``no trend``; claim 1's "as rewardless states
    grow" is a rising effect). Claim 3's rows hold its two trends' ``best_rho`` / ``best_p``
    and ``population_rho`` / ``population_p``. Beside each p is Holm's adjusted one over every
    test of the rows (``p_holm``, ``trend_p_holm``, ``best_p_holm``, ``population_p_holm``),
    and the words mark a reading it keeps significant with :data:`HOLM_MARK`. The shares are
    every share a cell of the (preset, env) ran at and, for presets in ``complete``, every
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
                rho, p, spanned = effect_trend(shares, [test and test["effect_r"]
                                                         for test in found])
                row = {**base, "claim": claim, "against": against, "b_preset": b_preset,
                       "outcomes": [_outcome(test) for test in found],
                       "p": [test and test["p"] for test in found],
                       "trend_rho": rho, "trend_p": p, "trend_n": spanned}
                rows.append({**row, **_overall(cells, row)})
            trend = trends.get((preset, env_id, evo))
            rows.append({**base, "claim": 3, "against": None, "b_preset": None,
                         "trend_rho": None, "trend_p": None, "trend_n": 0,
                         "overall_z": None, "overall_p": None, "overall_n": 0,
                         "overall_outcome": "not tested",
                         **_instinct_outcomes(trend, shares)})
    _correct(rows)
    for r in rows:
        r.update(_texts(r))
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

    ``claims.csv`` has one line per row and share: its outcome, p and Holm's adjusted p, the
    row's verdict and its effect's trend (``trend_rho``, ``trend_p``, ``trend_p_holm``).

    :returns: ``{name: path}`` of the files written.
    """
    if not rows:
        return {}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    shares = sorted({s for r in rows for s in r["shares"]})
    display = [["Preset", "Environment", "Method", "Claim", "Against",
                *[f"{s:.0%}" for s in shares], "Verdict", "All shares", "Effect vs share"]]
    long = [["preset", "env_id", "method", "claim", "against", "b_preset", "rewardless",
             "outcome", "p", "p_holm", "verdict", "overall_z", "overall_p", "overall_p_holm",
             "trend_rho", "trend_p", "trend_p_holm"]]
    for r in rows:
        by_share = {s: o + kept_mark(q) for s, o, q in zip(r["shares"], r["outcomes"], r["p_holm"])}
        display.append([r["preset"], r["env_id"], METHOD_LABELS[r["method"]], CLAIMS[r["claim"]],
                        against_text(r), *[by_share.get(s, "n/a") for s in shares],
                        r["verdict"], r["overall"], r["trend"]])
        long += [[r["preset"], r["env_id"], r["method"], r["claim"], r["against"] or "",
                  r["b_preset"] or "", s, o, _blank(p), _blank(q), r["verdict"],
                  _blank(r["overall_z"]), _blank(r["overall_p"]), _blank(r["overall_p_holm"]),
                  _blank(r["trend_rho"]), _blank(r["trend_p"]), _blank(r["trend_p_holm"])]
                 for s, o, p, q in zip(r["shares"], r["outcomes"], r["p"], r["p_holm"])]
    places = _family(rows)
    tests = sum(key == "p" for _, key, _ in places)
    read = [place for place in places if _p_at(*place) < ALPHA]
    kept = sum(_p_at(*place, adjusted=True) < ALPHA for place in read)
    legend = (f"Claims 1-2, per share: Evo-RL's re-scored final values against the baseline's, "
              f"two-sided Mann-Whitney U: ahead / behind (p < {ALPHA}), level, `n < 2` (too few "
              f"trials to test), `not run`, or `n/a` (not a share of the env's grid). Claim 3, "
              f"per share: the instinct ratio of the final best agents / of the last "
              f"generation's population (mean over trials); its verdict is Spearman's rho of "
              f"each against the share over every trial. All shares: van Elteren's stratified "
              f"test over the shares tested, each ranked on its own (normal two-sided p). Effect "
              f"vs share: Spearman's rho of the per-share effect size (rank-biserial r) against "
              f"the share, exact two-sided p; claim 1's \"as rewardless states grow\" is a "
              f"rising effect. The {tests} tests "
              f"of claims 1-2 here are uncorrected: if Evo-RL and its baselines did not differ "
              f"anywhere, chance alone would make about {tests * ALPHA:.0f} of them read ahead "
              f"or behind. Corrected: of all {len(places)} tests the table reads (those, the "
              f"all-shares tests, the trends and claim 3's trends), {len(read)} have p < {ALPHA}; "
              f"{kept} of them stay under it after Holm's step-down correction over the "
              f"{len(places)} (family-wise error {ALPHA}), marked {HOLM_MARK}.")
    md = _markdown("The paper's three claims, share by share", display, legend)
    files = {"claims.md": md, "claims.csv": _display_csv(long),
             "claims_display.csv": _display_csv(display)}
    return _write_files(out, files)


def _blank(value: float | None) -> float | str:
    return "" if value is None else value
