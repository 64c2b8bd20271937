"""``write_report``: finished run folders in, the paper's tables and every figure out.

The report folder gets ``table1.md/.csv``, ``table2.md/.csv``, ``claims.md/.csv`` (the paper's
three claims as verdicts, share by share), ``significance.md/.csv``, ``instinct.md/.csv`` (the
third claim's trend test), the figures
(``convergence_<preset>_<env>.png``, ``ea_only_<preset>.png``, ``instinct_ratio_<preset>.png``,
``mask_<env>.png``, ``coverage_<env>.png``, ``tree_<env>.txt`` and ``tree_<env>.png``) and
``report.md``, which states the scale (budget, trials, sizes) the numbers come from, what
each preset is (which settings are the paper's and which are ours), which final values the
tables and tests use, and links everything.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from evorl_deap.bt import render as render_tree
from evorl_deap.experiments import figures, verdict_figures
from evorl_deap.experiments import folder as fs
from evorl_deap.experiments.agreement import paper_agreement, write_agreement_table
from evorl_deap.experiments.claims import claim_rows, write_claims_table
from evorl_deap.experiments.instinct import instinct_trend, write_instinct_table
from evorl_deap.experiments.policy import load_policy
from evorl_deap.experiments.rescoring import RESCORE_EPISODES
from evorl_deap.experiments.results import Run, load_runs, pool
from evorl_deap.experiments.spec import METHOD_LABELS
from evorl_deap.experiments.tables import check_complete, significance, write_tables

__all__ = ["write_report"]


def _read(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise fs.FolderError(f"cannot read {path}: {exc}") from None


def _safe(name: str) -> str:
    return name.replace("/", "_").replace(":", "_")


def _showcase(runs: list[Run], env_id: str) -> Run | None:
    """The run whose agent the per-env figures show: the best Evo-RL run at the largest
    rewardless share, else the best EA-only run."""
    for family in ("evo", "ea"):
        group = [r for r in runs if r.config.env_id == env_id and r.config.family == family]
        if group:
            top = max(r.config.rewardless for r in group)
            return max((r for r in group if r.config.rewardless == top),
                       key=lambda r: (r.summary["final_best"], -r.config.seed))
    return None


#: What each preset is, in the report's words.
PRESET_LINES = {
    "paper": "the paper's evolutionary settings (its Section 5) exactly, plus our RL settings: "
             "the paper states no RL hyperparameter (no epsilon, learning rate, network, "
             "replay or target setting), so the learner configs' defaults and the constant "
             "exploration are ours",
    "lineage": "the paper preset plus two changes of ours: exploration decaying with the "
               "lineage's age and, for Q-tables, the visit-weighted merge",
}


def _final_value_lines(runs: list[Run]) -> list[str]:
    missing = sum(r.summary.get("final_rescored") is None for r in runs)
    lines = [
        "* final values: the best of the last generation (the paper's \"final rewards after "
        "the last evaluation\"; RL-only: its last greedy evaluation) and, in brackets, the "
        f"re-scored value: each run's final best agent (hall of fame; RL-only: the final "
        f"policy) on {RESCORE_EPISODES} fresh episodes whose seeds no training or selection "
        "used; the significance tests use the re-scored values",
    ]
    if missing:
        lines.append(f"* {missing} of {len(runs)} runs predate re-scoring: their "
                     "last-generation value stands in (marked `n/a` or `*` in the tables)")
    spacing = sorted({int(r.rows[0]["episodes"]) for r in runs
                      if r.config.family == "rl" and r.rows})
    if spacing:
        lines.append("* RL-only greedy evaluations every "
                     f"{', '.join(f'{s:,}' for s in spacing)} training episodes "
                     "(`@ N` resolves to that step)")
    return lines


def _scale_lines(runs: list[Run], cells: dict) -> list[str]:
    budgets = sorted({r.config.budget for r in runs})
    trials = sorted({c.n for c in cells.values()})
    sizes = sorted({(r.config.population_size, r.config.infancy_episodes,
                     r.config.eval_episodes) for r in runs if r.config.family != "rl"})
    presets = sorted({r.config.preset for r in runs})
    lines = [
        f"* {len(runs)} finished runs in {len(cells)} cells; trials per cell: "
        f"{', '.join(map(str, trials))}",
        f"* budget per run (training episodes): {', '.join(f'{b:,}' for b in budgets)} "
        f"(the paper: 60,000)",
        "* a run ends at its first solved evaluation, as the paper's did"
        if runs[0].config.stop_when_solved else
        "* every run trains its whole budget (the paper ended a run once solved)",
        *[f"* preset {p}: {PRESET_LINES.get(p, 'not one of the shipped presets')}"
          for p in presets],
        *[f"* settings {name}: the {name.split('/')[0]} preset with settings of the runs' own "
          f"(each run's config.json holds them), shown as rows of their own"
          for name in sorted({k[0] for k in cells} - set(presets))],
    ]
    if sizes:
        lines.append("* population / infancy / maturity episodes: "
                     + "; ".join(f"{p} / {i} / {e}" for p, i, e in sizes)
                     + " (the paper: 30 / 10 / 100)")
    return lines


def write_report(paths: list[str | Path], out: str | Path,
                 grid: dict[str, Any] | None = None,
                 complete: Sequence[str] = ()) -> dict[str, Path]:
    """Read every finished run at or below ``paths`` and write the report into ``out``.

    ``complete`` names presets (e.g. ``["paper"]``) whose tables get a row for every env and
    share of ``grid`` (default: the paper's), so cells not yet run read ``not run``.

    Every input is read and checked (the runs, the showcased agents' files) before anything is
    written. The report is then written into a temporary folder beside ``out`` and moved into
    ``out`` only when it is whole, so a failure leaves ``out`` as it was.

    :returns: ``{file name: path}`` of everything written.
    :raises FolderError: if no finished run is found, a run's files are not valid, or ``out``
        cannot be written.
    :raises ValueError: naming a ``complete`` entry that is not a preset.
    """
    complete = check_complete(complete)
    runs = load_runs(paths)
    cells = pool(runs)
    envs = sorted({k[1] for k in cells})
    shows = {env_id: _showcase(runs, env_id) for env_id in envs}
    agents = {env_id: (load_policy(show.folder), _read(show.folder / fs.TREE_RENDER))
              for env_id, show in shows.items() if show is not None}
    out = fs.check_output(out, "--out")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=f".{out.name}-", dir=out.parent))
    except OSError as exc:
        raise fs.FolderError(f"cannot create report folder {out}: "
                             f"{exc.strerror or exc}") from None
    try:
        written = _write(runs, cells, shows, agents, stage, grid, complete)
        try:
            out.mkdir(exist_ok=True)
        except OSError as exc:
            raise fs.FolderError(f"cannot create report folder {out}: "
                                 f"{exc.strerror or exc}") from None
        for name, path in written.items():
            os.replace(path, out / name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return {name: out / name for name in written}


def _write(runs: list[Run], cells: dict, shows: dict, agents: dict, out: Path,
           grid: dict[str, Any] | None, complete: tuple[str, ...]) -> dict[str, Path]:
    presets = sorted({k[0] for k in cells})
    envs = sorted({k[1] for k in cells})
    written = write_tables(cells, out, grid, complete)
    written.update(write_instinct_table(cells, out))
    claims = claim_rows(cells, grid, complete)
    written.update(write_claims_table(claims, out))
    agreement = paper_agreement(cells)
    written.update(write_agreement_table(agreement, out))
    solvers = instinct_trend(cells)
    shifts = significance(cells)
    figs: list[tuple[str, Path]] = []

    def add(title: str, path: Path | None) -> None:
        if path is not None:
            written[path.name] = path
            figs.append((title, path))

    for preset in presets:
        for env_id in envs:
            add(f"Convergence on {env_id} ({preset})", figures.plot_convergence(
                cells, preset, env_id, out / f"convergence_{_safe(preset)}_{_safe(env_id)}.png"))
        add(f"EA-only ({preset})",
            figures.plot_ea_only(cells, preset, out / f"ea_only_{_safe(preset)}.png"))
        add(f"Instinct ratio vs rewardless share ({preset})",
            figures.plot_instinct_ratio(cells, preset, out / f"instinct_ratio_{_safe(preset)}.png"))
        add(f"Claims 1-2 share by share ({preset})",
            verdict_figures.plot_claims(claims, preset, out / f"claims_{_safe(preset)}.png"))
        add(f"How large the differences are ({preset})",
            verdict_figures.plot_shifts(shifts, preset, out / f"shifts_{_safe(preset)}.png"))
        add(f"Who does the solving ({preset})",
            verdict_figures.plot_solvers(solvers, preset, out / f"solvers_{_safe(preset)}.png"))
    add("Does each cell reproduce the paper's?",
        verdict_figures.plot_agreement(agreement, out / "agreement.png"))
    trees: list[str] = []
    for env_id in envs:
        show = shows[env_id]
        share = max(r.config.rewardless for r in runs if r.config.env_id == env_id)
        seed = show.config.seed if show is not None else 0
        if show is not None and show.config.family == "evo":
            share = show.config.rewardless
        source = show or next(r for r in runs if r.config.env_id == env_id)
        add(f"Rewardless mask of {env_id} at {share:.0%}",
            figures.plot_mask(env_id, share, seed, out / f"mask_{_safe(env_id)}.png",
                              env_kwargs=source.config.env_kwargs, bins=source.config.bins))
        if show is None:
            continue
        policy, render = agents[env_id]
        add(f"Instinct coverage over the mask: {show.config.name}",
            figures.plot_coverage(policy, out / f"coverage_{_safe(env_id)}.png"))
        tree_txt = out / f"tree_{_safe(env_id)}.txt"
        tree_txt.write_text(f"# {show.config.name}: final best {show.summary['final_best']:.2f}"
                            f"\n{show.summary.get('best_tree')}\n\n{render}")
        written[tree_txt.name] = tree_txt
        png = out / f"tree_{_safe(env_id)}.png"
        png.write_bytes(render_tree(policy.tree, policy.pset, fmt="png"))
        add(f"Best tree of {show.config.name}", png)
        trees.append(f"**{env_id}** ({METHOD_LABELS[show.config.method]}, "
                     f"{show.config.rewardless:.0%} rewardless, seed {show.config.seed}): "
                     f"`{show.summary.get('best_tree')}` (see `{tree_txt.name}`)")

    parts = ["# evorl-deap report", "", *_scale_lines(runs, cells), *_final_value_lines(runs),
             ""]
    for name in ("table1.md", "table2.md", "claims.md", "significance.md", "agreement.md",
                 "instinct.md"):
        if name in written:
            parts += [written[name].read_text(), ""]
    parts += ["✓ solved (the mean last-generation value reaches the reward threshold), ✗ not "
              "solved; `@ N`: training episodes until the mean curve first reached the "
              "threshold. EA-only ignores the reward mask, so its runs fill every row.", ""]
    if trees:
        parts += ["### Best instincts", "", *[f"* {t}" for t in trees], ""]
    parts += ["### Figures", ""] + [f"* [{t}]({p.name})" for t, p in figs]
    (out / "report.md").write_text("\n".join(parts) + "\n")
    written["report.md"] = out / "report.md"
    return written
