"""The report's figures, drawn with matplotlib's object API (no pyplot state, headless).

Convergence curves with SEM bands per rewardless level (the paper's Figure 5), EA-only curves
(Figure 6), the instinct ratio against the rewardless share (Figure 7), the rewardless mask
(Figure 4), and two figures the paper lacks: where the best instinct claims which action and
where it leaves the decision to the learner, over two state dimensions, drawn on top of the
rewardless mask. The figures that read the tests (the claims grid, who does the solving) are
in :mod:`~evorl_deap.experiments.verdict_figures`; the best agent's tree is drawn by
:func:`evorl_deap.render`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evorl_deap.envs import make_env, plot_rewardless_mask
from evorl_deap.experiments.results import Cell, sem
from evorl_deap.experiments.spec import EVO_METHODS, METHOD_LABELS, METHODS

__all__ = [
    "PLOT_DIMS",
    "plot_convergence",
    "plot_coverage",
    "plot_ea_only",
    "plot_instinct_ratio",
    "plot_mask",
]

#: The two observation dimensions drawn per env family, with their names.
PLOT_DIMS: dict[str, tuple[tuple[int, int], tuple[str, str]]] = {
    "CartPole": ((2, 3), ("pole angle [rad]", "pole angular velocity")),
    "Acrobot": ((4, 5), ("joint-1 angular velocity", "joint-2 angular velocity")),
    "MountainCar": ((0, 1), ("position", "velocity")),
}


def _dims(env_id: str, binning) -> tuple[tuple[int, ...], tuple[str, ...]]:
    """The plotted dimensions and their names: the family's, else the first two (one for a
    1-D or ``Discrete`` observation space)."""
    if binning.ndim == 1:
        return (0,), ("state" if binning.discrete else "x0",)
    family = env_id.split(":")[-1].split("/")[-1].split("-")[0]
    dims, labels = PLOT_DIMS.get(family, ((0, 1), ("x0", "x1")))
    if max(dims) >= binning.ndim:
        return (0, 1), ("x0", "x1")
    return dims, labels


def _run_env(config, rewardless: float | None = None, seed: int | None = None):
    """The rewardless env a run trained on (its env kwargs, bins and mask seed)."""
    return make_env(config.env_id, config.rewardless if rewardless is None else rewardless,
                    mask_seed=config.seed if seed is None else seed, bins=config.bins,
                    **config.env_kwargs)


def _figure(n_panels: int, width: float = 4.2, height: float = 3.2):
    from matplotlib.figure import Figure

    cols = min(n_panels, 3)
    rows = -(-n_panels // cols)
    fig = Figure(figsize=(width * cols, height * rows), layout="constrained")
    axes = [fig.add_subplot(rows, cols, i + 1) for i in range(n_panels)]
    return fig, axes


def _wrapped(title: str, axes) -> str:
    """A figure title that fits: one panel is too narrow for it on one line."""
    return title.replace(" (preset", "\n(preset") if len(axes) == 1 else title


def _band(ax, cell: Cell, label: str, color=None) -> None:
    x, mean, spread = cell.curve()
    (line,) = ax.plot(x, mean, label=label, color=color, linewidth=1.4)
    ax.fill_between(x, mean - spread, mean + spread, color=line.get_color(), alpha=0.2,
                    linewidth=0)


def _threshold(ax, cells: list[Cell]) -> None:
    threshold = cells[0].threshold if cells else None
    if threshold is not None:
        ax.axhline(threshold, color="red", linewidth=1.0, linestyle="--", label="threshold")


def _suptitle(fig, text: str) -> None:
    """A figure title wrapped to the figure's width, so a one-panel figure does not cut it."""
    import textwrap

    fig.suptitle(textwrap.fill(text, width=max(24, int(fig.get_figwidth() * 8))))


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    return path


def plot_convergence(cells: dict[tuple, Cell], preset: str, env_id: str, path: Path) -> Path | None:
    """One panel per learner method of ``env_id``, one curve (mean ± SEM band) per share."""
    methods = [m for m in METHODS if m != "ea"
               and any(k[:3] == (preset, env_id, m) for k in cells)]
    if not methods:
        return None
    fig, axes = _figure(len(methods))
    for ax, method in zip(axes, methods):
        group = [c for k, c in sorted(cells.items()) if k[:3] == (preset, env_id, method)]
        for c in group:
            _band(ax, c, f"{c.rewardless:.0%}")
        _threshold(ax, group)
        ax.set_title(f"{METHOD_LABELS[method]} ({env_id})")
        ax.set_xlabel("training episodes")
        ax.set_ylabel("best return (true reward)")
        ax.legend(title="rewardless", fontsize=7, title_fontsize=7)
    _suptitle(fig, f"Convergence, mean ± SEM over trials (preset {preset})")
    return _save(fig, path)


def plot_ea_only(cells: dict[tuple, Cell], preset: str, path: Path) -> Path | None:
    """EA-only per environment (mean ± SEM band); one curve: it never sees the reward mask."""
    group = [c for k, c in sorted(cells.items()) if k[0] == preset and k[2] == "ea"]
    if not group:
        return None
    fig, axes = _figure(len(group))
    for ax, c in zip(axes, group):
        _band(ax, c, f"EA-only ({c.n} trials)")
        _threshold(ax, [c])
        ax.set_title(f"EA-only ({c.env_id})")
        ax.set_xlabel("evaluations (training episodes)")
        ax.set_ylabel("best return")
        ax.legend(fontsize=7)
    _suptitle(fig, f"EA-only, mean ± SEM over trials (preset {preset})")
    return _save(fig, path)


def plot_instinct_ratio(cells: dict[tuple, Cell], preset: str, path: Path) -> Path | None:
    """Final instinct ratio against the rewardless share, per env and Evo-RL method, mean ±
    SEM over trials: the last generation's population average (solid) and the final best
    agent's (dashed, the agent the tables score; 0 where its learner chose every action)."""
    keys = [k for k in cells if k[0] == preset and k[2] in EVO_METHODS]
    envs = sorted({k[1] for k in keys})
    if not envs:
        return None
    fig, axes = _figure(len(envs))
    for ax, env_id in zip(axes, envs):
        for i, method in enumerate(EVO_METHODS):
            group = sorted((c for k, c in cells.items() if k[:3] == (preset, env_id, method)),
                           key=lambda c: c.rewardless)
            if not group:
                continue
            x = [c.rewardless for c in group]
            color = f"C{i}"
            for values, style, label in (
                    ([c.instinct for c in group], "-", "population"),
                    ([c.best_instinct for c in group], "--", "best agent")):
                ax.errorbar(x, [float(v.mean()) for v in values], yerr=[sem(v) for v in values],
                            marker="o", capsize=3, color=color, linestyle=style,
                            label=f"{METHOD_LABELS[method]}, {label}")
        ax.set_title(f"Instinct ratio ({env_id})")
        ax.set_xlabel("rewardless share")
        ax.set_ylabel("share of maturity steps by the instinct")
        ax.set_ylim(-0.02, 1.02)
        ax.legend(fontsize=7)
    _suptitle(fig, f"Instinct ratio vs rewardless share (preset {preset})")
    return _save(fig, path)


def plot_mask(env_id: str, rewardless: float, seed: int, path: Path, *,
              env_kwargs: dict | None = None, bins=None) -> Path:
    """The rewardless mask a run trained on (``mask_seed`` = the run seed), over two
    dimensions (one for a 1-D or ``Discrete`` observation space).

    :param env_kwargs: the run's keyword arguments for ``gym.make``.
    :param bins: the run's bins per dimension (``None``: the defaults).
    """
    env = make_env(env_id, rewardless, mask_seed=seed, bins=bins, **(env_kwargs or {}))
    try:
        dims, labels = _dims(env_id, env.binning)
        fig = plot_rewardless_mask(env, dims=dims, labels=labels)
    finally:
        env.close()
    # One title over the mask's own (a suptitle would be clipped for long module ids).
    ax = fig.axes[0]
    ax.set_title(f"{env_id}: {rewardless:.0%} rewardless (seed {seed})\n{ax.get_title()}")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    return path


def plot_coverage(policy, path: Path, resolution: int = 80) -> Path:
    """Where the instinct claims which action, and where the learner decides, over the env's
    two plotted dimensions (the others held at a reset state), with the rewardless bins of
    that same slice hashed: does evolution hand rewardless regions to the instinct?"""
    from matplotlib.collections import PatchCollection
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch, Rectangle

    from evorl_deap.experiments.policy import decision_grid

    config = policy.config
    env = _run_env(config)
    try:
        fill, _ = env.reset(seed=0)
        binning, mask = env.binning, np.asarray(env.mask, dtype=bool)
    finally:
        env.close()
    dims, labels = _dims(config.env_id, binning)
    if binning.ndim == 1:
        return _plot_coverage_1d(policy, binning, mask, labels[0], path, resolution)
    xe, ye = binning.cell_edges(dims[0]), binning.cell_edges(dims[1])
    xs, ys, decision = decision_grid(policy, dims, ((xe[0], xe[-1]), (ye[0], ye[-1])), fill,
                                     resolution)
    gx, gy = np.meshgrid(xs, ys)
    obs = np.tile(np.asarray(fill, dtype=np.float64), (gx.size, 1))
    obs[:, dims[0]], obs[:, dims[1]] = gx.ravel(), gy.ravel()
    rewardless = mask[binning.index_batch(obs)].reshape(gx.shape)
    cx, cy = np.meshgrid((xe[:-1] + xe[1:]) / 2, (ye[:-1] + ye[1:]) / 2, indexing="ij")
    centres = np.tile(np.asarray(fill, dtype=np.float64), (cx.size, 1))
    centres[:, dims[0]], centres[:, dims[1]] = cx.ravel(), cy.ravel()
    cell_flags = mask[binning.index_batch(centres)].reshape(cx.shape)

    n_actions = int(policy.pset.bt_spec.n_actions) if policy.pset is not None else 0
    palette = ["#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2"]
    colors = ["#ffffff"] + [palette[k % len(palette)] for k in range(n_actions)]
    fig = Figure(figsize=(6, 5), layout="constrained")
    ax = fig.add_subplot()
    ax.pcolormesh(xs, ys, decision + 1, cmap=ListedColormap(colors), vmin=-0.5,
                  vmax=n_actions + 0.5, alpha=0.6, shading="nearest")
    hatched = [Rectangle((xe[i], ye[j]), xe[i + 1] - xe[i], ye[j + 1] - ye[j])
               for i, j in np.argwhere(cell_flags)]
    ax.add_collection(PatchCollection(hatched, facecolor="none", edgecolor="black",
                                      hatch="///", linewidth=0.4))
    ax.set_xticks(xe, minor=True)
    ax.set_yticks(ye, minor=True)
    ax.grid(which="minor", color="0.75", linewidth=0.4)
    ax.set_xlim(xe[0], xe[-1])
    ax.set_ylim(ye[0], ye[-1])
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    handles = [Patch(facecolor=colors[0], edgecolor="0.5", label="learner decides")]
    handles += [Patch(facecolor=colors[k + 1], alpha=0.6, label=f"instinct: a{k}")
                for k in range(n_actions)]
    handles.append(Patch(facecolor="none", edgecolor="black", hatch="///", label="rewardless"))
    ax.legend(handles=handles, fontsize=7, loc="upper right", framealpha=0.9)
    claimed = decision >= 0
    where = rewardless > 0
    share_in = float(claimed[where].mean()) if where.any() else 0.0
    share_out = float(claimed[~where].mean()) if (~where).any() else 0.0
    ax.set_title(f"{config.env_id} {METHOD_LABELS[config.method]}, {config.rewardless:.0%} "
                 f"rewardless (seed {config.seed})\ninstinct claims {share_in:.0%} of "
                 f"rewardless and {share_out:.0%} of rewarded points in this slice",
                 fontsize=9)
    return _save(fig, path)


def _coverage_title(config, claimed: np.ndarray, rewardless: np.ndarray) -> str:
    share_in = float(claimed[rewardless].mean()) if rewardless.any() else 0.0
    share_out = float(claimed[~rewardless].mean()) if (~rewardless).any() else 0.0
    return (f"{config.env_id} {METHOD_LABELS[config.method]}, {config.rewardless:.0%} "
            f"rewardless (seed {config.seed})\ninstinct claims {share_in:.0%} of "
            f"rewardless and {share_out:.0%} of rewarded points")


def _plot_coverage_1d(policy, binning, mask: np.ndarray, label: str, path: Path,
                      resolution: int) -> Path:
    """:func:`plot_coverage` for a 1-D or ``Discrete`` observation space: one row of
    states (every state of a ``Discrete`` space, ``resolution`` points of a 1-D ``Box``)."""
    from matplotlib.collections import PatchCollection
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch, Rectangle

    edges = binning.cell_edges(0)
    if binning.discrete:
        xs = np.arange(int(binning.low[0]), int(binning.high[0]))
        obs = xs.astype(np.int64)
        x_edges = np.arange(len(xs) + 1) + xs[0] - 0.5
    else:
        x_edges = np.linspace(edges[0], edges[-1], resolution + 1)
        xs = (x_edges[:-1] + x_edges[1:]) / 2
        obs = xs.astype(np.float32)[:, None]
    actions, claimed = policy.instinct.batch(obs)
    decision = np.where(claimed, actions, -1)
    rewardless = mask[binning.index_batch(obs)]
    n_actions = int(policy.pset.bt_spec.n_actions) if policy.pset is not None else 0
    palette = ["#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2"]
    colors = ["#ffffff"] + [palette[k % len(palette)] for k in range(n_actions)]
    width = min(max(6.0, len(xs) * 0.25), 14.0) if binning.discrete else 8.0
    fig = Figure(figsize=(width, 2.8), layout="constrained")
    ax = fig.add_subplot()
    ax.pcolormesh(x_edges, [0.0, 1.0], (decision + 1)[None, :], cmap=ListedColormap(colors),
                  vmin=-0.5, vmax=n_actions + 0.5, alpha=0.6)
    # One hatched rectangle per rewardless bin (for a Discrete space, per state).
    cell_edges = x_edges if binning.discrete else edges
    cells = [Rectangle((cell_edges[i], 0.0), cell_edges[i + 1] - cell_edges[i], 1.0)
             for i in np.flatnonzero(mask)]
    ax.add_collection(PatchCollection(cells, facecolor="none", edgecolor="black",
                                      hatch="///", linewidth=0.4))
    ax.set_xlim(x_edges[0], x_edges[-1])
    ax.set_ylim(0.0, 1.0)
    ax.set_yticks([])
    ax.set_xlabel(label)
    handles = [Patch(facecolor=colors[0], edgecolor="0.5", label="learner decides")]
    handles += [Patch(facecolor=colors[k + 1], alpha=0.6, label=f"instinct: a{k}")
                for k in range(n_actions)]
    handles.append(Patch(facecolor="none", edgecolor="black", hatch="///", label="rewardless"))
    ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.set_title(_coverage_title(policy.config, decision >= 0, rewardless), fontsize=9)
    return _save(fig, path)
