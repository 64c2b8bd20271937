"""Draw a rewardless mask over two observation dimensions (the paper's Figure 4).

matplotlib is an optional extra, imported only inside :func:`plot_rewardless_mask`. The figure
is built with ``matplotlib.figure.Figure`` (no pyplot state), so it works headless and in
worker processes.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from evorl_deap.envs.binning import Binning

__all__ = ["plot_rewardless_mask", "projected_share"]


def _binning_and_mask(source: Any, mask: np.ndarray | None) -> tuple[Binning, np.ndarray]:
    if isinstance(source, Binning):
        if mask is None:
            raise ValueError("mask is required when source is a Binning")
        binning = source
    elif isinstance(source, tuple) and len(source) == 2 and isinstance(source[0], Binning):
        binning, mask = source
    else:
        get = getattr(source, "get_wrapper_attr", None)
        try:
            if hasattr(source, "binning") and hasattr(source, "mask"):
                binning, found = source.binning, source.mask
            elif get is not None:
                binning, found = get("binning"), get("mask")
            else:
                raise AttributeError
        except AttributeError:
            raise TypeError(
                "source must be a RewardlessStates / RewardlessVectorEnv (or an env wrapping "
                f"one), a Binning with mask=, or a (Binning, mask) pair; got "
                f"{type(source).__name__}"
            ) from None
        mask = found if mask is None else mask
    mask = np.asarray(mask, dtype=bool).reshape(-1)
    if mask.size != binning.n_bins:
        raise ValueError(f"mask must have {binning.n_bins} entries; got {mask.size}")
    return binning, mask


def projected_share(binning: Binning, mask: np.ndarray, dims: Sequence[int]) -> np.ndarray:
    """Share of rewardless bins in each cell of the grid over ``dims``.

    The mask is reshaped to the binning's grid and averaged over every other dimension, so a
    cell holds 0.0 (no bin behind it is rewardless), 1.0 (all are) or a share in between.
    For a 2-D space the shares are exactly the mask. The result has shape
    ``(counts[dims[0]], counts[dims[1]])`` (``(counts[dims[0]],)`` for one dimension).

    :param binning: the binning of the mask.
    :param mask: flat bool mask of length ``binning.n_bins``.
    :param dims: the dimensions to keep, in output-axis order.
    """
    grid = np.asarray(mask, dtype=np.float64).reshape(binning.shape)
    others = tuple(d for d in range(binning.ndim) if d not in dims)
    share = grid.mean(axis=others) if others else grid
    kept = [d for d in range(binning.ndim) if d in dims]
    return np.transpose(share, [kept.index(d) for d in dims])


def _check_dims(dims: Any, ndim: int) -> tuple[int, ...]:
    want = 1 if ndim == 1 else 2
    try:
        dims = tuple(int(d) for d in dims)
    except (TypeError, ValueError):
        raise ValueError(f"dims must be {want} dimension indices; got {dims!r}") from None
    if ndim == 1 and dims == (0, 1):
        dims = (0,)
    if len(dims) != want or len(set(dims)) != want or not all(0 <= d < ndim for d in dims):
        raise ValueError(
            f"dims must be {want} distinct dimension indices in [0, {ndim}); got {dims!r}"
        )
    return dims


def plot_rewardless_mask(
    source: Any,
    dims: Sequence[int] = (0, 1),
    ax: Any = None,
    path: str | Path | None = None,
    *,
    mask: np.ndarray | None = None,
    labels: Sequence[str] | None = None,
    title: str | None = None,
) -> Any:
    """Draw the rewardless bins over two observation dimensions; hashed cells are rewardless.

    With two dimensions in the space (MountainCar: 16 x 16 = 256 bins, the paper's figure)
    every hashed cell is one rewardless bin. With more, the grid over ``dims`` is a projection:
    a cell's grey level is the share of rewardless bins behind it over all other dimensions
    (:func:`projected_share`, with a colour bar), and cells whose bins are all rewardless are
    hashed. A 1-D space (e.g. ``Discrete``) is drawn as one row of cells.

    :param source: a :class:`~evorl_deap.envs.RewardlessStates` or
        :class:`~evorl_deap.envs.RewardlessVectorEnv` (or an env wrapping one), a
        ``(Binning, mask)`` pair, or a :class:`~evorl_deap.envs.Binning` with ``mask=``.
    :param dims: the two observation dimensions for the x and y axes.
    :param ax: a matplotlib ``Axes`` to draw into; default a new figure.
    :param path: if given, the figure is saved there (PNG, PDF, ... by suffix).
    :param mask: the flat mask, when ``source`` is a ``Binning``.
    :param labels: axis labels for the two dimensions (default ``x<dim>``).
    :param title: figure title (default: the number and share of rewardless bins).
    :returns: the matplotlib ``Figure``.
    """
    from matplotlib.collections import PatchCollection
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    binning, mask = _binning_and_mask(source, mask)
    dims = _check_dims(dims, binning.ndim)
    if labels is None:
        labels = [f"x{d}" for d in dims]
    if len(labels) != len(dims):
        raise ValueError(f"labels must have {len(dims)} entries; got {len(labels)}")
    if ax is None:
        fig = Figure(figsize=(5, 4.5))
        ax = fig.add_subplot()
    else:
        fig = ax.figure

    share = projected_share(binning, mask, dims)
    xe = binning.cell_edges(dims[0])
    if len(dims) == 1:
        share = share[:, None]
        ye = np.array([0.0, 1.0])
    else:
        ye = binning.cell_edges(dims[1])
    if binning.ndim > 2:  # a projection: grey levels give the share behind each cell
        mesh = ax.pcolormesh(xe, ye, share.T, cmap="Greys", vmin=0.0, vmax=1.0, alpha=0.6)
        fig.colorbar(mesh, ax=ax, label="share of rewardless bins")
    full = np.argwhere(share >= 1.0)
    hatched = [
        Rectangle((xe[i], ye[j]), xe[i + 1] - xe[i], ye[j + 1] - ye[j]) for i, j in full
    ]
    ax.add_collection(
        PatchCollection(hatched, facecolor="none", edgecolor="black", hatch="///", linewidth=0.4)
    )
    ax.set_xlim(xe[0], xe[-1])
    ax.set_ylim(ye[0], ye[-1])
    ax.set_xticks(xe, minor=True)
    ax.set_yticks(ye, minor=True)
    ax.grid(which="minor", color="0.8", linewidth=0.4)
    ax.set_xlabel(labels[0])
    if len(dims) == 2:
        ax.set_ylabel(labels[1])
    else:
        ax.set_yticks([])
    k = int(mask.sum())
    ax.set_title(
        title if title is not None
        else f"{k} of {binning.n_bins} bins rewardless ({k / binning.n_bins:.0%})"
    )
    if path is not None:
        fig.savefig(path, dpi=120, bbox_inches="tight")
    return fig
