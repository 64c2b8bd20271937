"""Uniform binning of an observation space into a flat set of cells.

One ``Binning`` is shared by the rewardless-state wrapper (which marks cells rewardless) and
the tabular Q-learner (whose states default to the same cells, the paper's setup). Unbounded
dimensions are clipped to a finite range: either given by the user or, for the paper's
environments, the documented defaults in ``DEFAULT_RANGES``. Values outside the range fall
into the outermost cell of that dimension. :meth:`Binning.index` is plain Python (for one
observation); :meth:`Binning.index_batch` is the same arithmetic as a numba kernel (for the
batched evaluation, which bins every row at every step).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces
from numba import njit

from evorl_deap.kernels import interruptible

__all__ = [
    "Binning",
    "DEFAULT_BINS",
    "DEFAULT_RANGES",
    "MAX_DEFAULT_CELLS",
    "default_bins",
    "default_ranges",
    "make_binning",
]

#: Ranges for the paper's environments, per observation dimension. CartPole's position and
#: angle use the termination bounds (2.4 m, 12 degrees); its velocities, which gymnasium leaves
#: unbounded, use ranges that cover nearly all states a balancing or failing pole visits.
#: Acrobot and MountainCar are bounded; their spaces' own bounds are used.
DEFAULT_RANGES: dict[str, tuple[tuple[float, float], ...]] = {
    "CartPole": ((-2.4, 2.4), (-3.0, 3.0), (-0.2095, 0.2095), (-3.5, 3.5)),
}

#: Bins per dimension for the paper's environments: CartPole 10^4 cells (docs/design.rst), Acrobot
#: 6^6 = 46,656 cells (10^6 would make a Q-table per individual too large), MountainCar 16^2 =
#: 256 cells (the paper's Figure 4).
DEFAULT_BINS: dict[str, int] = {"CartPole": 10, "Acrobot": 6, "MountainCar": 16}

_FALLBACK_BINS = 10

#: Other environments get 10 bins per dimension, fewer where that grid would exceed this many
#: cells: LunarLander's 8 dimensions get 4 bins each (65,536 cells), not 10^8.
MAX_DEFAULT_CELLS = 100_000


def _family(env_id: str | None) -> str | None:
    if not env_id:
        return None
    return env_id.split("/")[-1].split("-")[0]


def default_bins(env_id: str | None, ndim: int) -> int:
    """Bins per dimension used when ``bins`` is not given: the documented count of a paper
    environment, else the largest count <= 10 whose grid has at most
    :data:`MAX_DEFAULT_CELLS` cells (at least 2)."""
    family = _family(env_id) or ""
    if family in DEFAULT_BINS:
        return DEFAULT_BINS[family]
    count = _FALLBACK_BINS
    while count > 2 and count ** max(int(ndim), 1) > MAX_DEFAULT_CELLS:
        count -= 1
    return count


def default_ranges(env_id: str | None) -> tuple[tuple[float, float], ...] | None:
    """The documented clipping ranges for ``env_id`` (e.g. ``"CartPole-v1"``), or ``None``."""
    return DEFAULT_RANGES.get(_family(env_id) or "")


@interruptible
@njit(cache=True)
def _index_kernel(obs, low, scale, top, strides):
    # Per element: shift, scale, floor, clip below at 0 (NaN too) and above at the last cell,
    # all in float64; the flat index is the integer sum over dimensions.
    n, ndim = obs.shape
    flat = np.zeros(n, dtype=np.int64)
    for i in range(n):
        for d in range(ndim):
            cell = np.floor((np.float64(obs[i, d]) - low[d]) * scale[d])
            if not cell > 0.0:
                cell = 0.0
            elif cell > top[d]:
                cell = top[d]
            flat[i] += np.int64(cell) * strides[d]
    return flat


@dataclass(frozen=True)
class Binning:
    """Uniform cells over ``[low, high]`` per dimension, flattened in C order.

    :param low: lower edge per dimension.
    :param high: upper edge per dimension (``high > low``).
    :param counts: number of cells per dimension (each >= 1).
    :param discrete: ``True`` for a ``Discrete`` space, where each state is its own cell.
    """

    low: tuple[float, ...]
    high: tuple[float, ...]
    counts: tuple[int, ...]
    discrete: bool = False

    def __post_init__(self) -> None:
        if not (len(self.low) == len(self.high) == len(self.counts)) or not self.counts:
            raise ValueError(
                f"low, high and counts must have one entry per dimension; got "
                f"{len(self.low)}, {len(self.high)} and {len(self.counts)}"
            )
        for d, (lo, hi, c) in enumerate(zip(self.low, self.high, self.counts)):
            if not (np.isfinite(lo) and np.isfinite(hi)) or lo >= hi:
                raise ValueError(
                    f"range of dimension {d} must be finite with low < high; got ({lo}, {hi})"
                )
            if int(c) != c or c < 1:
                raise ValueError(f"bins must be integers >= 1; dimension {d} got {c!r}")
        strides = np.ones(len(self.counts), dtype=np.int64)
        for d in range(len(self.counts) - 2, -1, -1):
            strides[d] = strides[d + 1] * self.counts[d + 1]
        object.__setattr__(self, "_strides", strides)
        object.__setattr__(self, "_n_bins", math.prod(int(c) for c in self.counts))
        object.__setattr__(self, "_low_a", np.asarray(self.low, dtype=np.float64))
        object.__setattr__(
            self,
            "_scale_a",
            np.asarray(self.counts, dtype=np.float64)
            / (np.asarray(self.high, dtype=np.float64) - self._low_a),
        )
        object.__setattr__(self, "_top_f", np.asarray(self.counts, dtype=np.float64) - 1)
        # Plain Python copies for the scalar path: numpy scalars cost 10x per element.
        object.__setattr__(
            self,
            "_scalar",
            tuple(
                zip(
                    self.low,
                    self._scale_a.tolist(),
                    [c - 1 for c in self.counts],
                    strides.tolist(),
                )
            ),
        )

    def __setstate__(self, state: dict) -> None:
        # Rebuild the derived arrays from the fields, so pickles made by any version load.
        for name in ("low", "high", "counts"):
            object.__setattr__(self, name, state[name])
        object.__setattr__(self, "discrete", state.get("discrete", False))
        self.__post_init__()

    @property
    def n_bins(self) -> int:
        """Total number of cells."""
        return self._n_bins

    @property
    def ndim(self) -> int:
        return len(self.counts)

    @property
    def shape(self) -> tuple[int, ...]:
        """Cells per dimension, the shape of :meth:`reshape`'d masks and tables."""
        return tuple(int(c) for c in self.counts)

    def index(self, obs) -> int:
        """Flat cell index of one observation."""
        if self.discrete:
            return int(obs) - int(self.low[0])
        values = obs.tolist() if isinstance(obs, np.ndarray) else list(obs)
        if len(values) != len(self._scalar):
            raise ValueError(
                f"obs must have {len(self._scalar)} values; got shape {np.shape(obs)}"
            )
        return self.index_values(values)

    def index_values(self, values) -> int:
        """:meth:`index` of one ``Box`` observation given as plain floats, unchecked: the
        face for plain-float loops (numpy scalars cost ten times as much per element).

        :param values: ``ndim`` Python floats (a tuple or list).
        """
        flat = 0
        for x, (lo, scale, top, stride) in zip(values, self._scalar):
            i = int((x - lo) * scale) if x > lo else 0
            flat += (top if i > top else i) * stride
        return flat

    def index_batch(self, obs) -> np.ndarray:
        """Flat cell indices of a batch of observations, shape ``(n,)``: per element the
        arithmetic of :meth:`index` (shift, scale, floor, clip; NaN to cell 0), so the cells
        are the same."""
        obs = np.asarray(obs)
        if self.discrete:
            return obs.reshape(-1).astype(np.int64) - int(self.low[0])
        if obs.ndim != 2 or obs.shape[1] != self.ndim:
            raise ValueError(f"obs must have shape (n, {self.ndim}); got {obs.shape}")
        if obs.dtype != np.float32:
            obs = obs.astype(np.float64, copy=False)
        return _index_kernel(np.ascontiguousarray(obs), self._low_a, self._scale_a,
                             self._top_f, self._strides)

    def cell_edges(self, dim: int) -> np.ndarray:
        """The ``counts[dim] + 1`` cell edges of one dimension (for plots)."""
        return np.linspace(self.low[dim], self.high[dim], self.counts[dim] + 1)


def make_binning(
    observation_space: spaces.Space,
    bins: int | Sequence[int] | None = None,
    ranges: Sequence[tuple[float, float] | None] | None = None,
    env_id: str | None = None,
) -> Binning:
    """Build the :class:`Binning` of an observation space.

    :param observation_space: a ``Box`` (any shape, flattened) or ``Discrete`` space.
    :param bins: one count for every dimension, or one per dimension; default
        :func:`default_bins` (``DEFAULT_BINS`` for the paper's environments, else 10 per
        dimension up to :data:`MAX_DEFAULT_CELLS` cells).
    :param ranges: ``(low, high)`` per dimension, or ``None`` entries to use the space's own
        finite bounds; needed for unbounded dimensions of environments without defaults.
    :param env_id: used to look up documented defaults for bins and ranges.
    """
    if isinstance(observation_space, spaces.Discrete):
        start = int(observation_space.start)
        return Binning((float(start),), (float(start + observation_space.n),),
                       (int(observation_space.n),), discrete=True)
    if not isinstance(observation_space, spaces.Box):
        raise ValueError(
            f"observation_space must be a Box or Discrete space to be binned; got "
            f"{type(observation_space).__name__}"
        )
    low = np.asarray(observation_space.low, dtype=np.float64).reshape(-1)
    high = np.asarray(observation_space.high, dtype=np.float64).reshape(-1)
    ndim = low.size
    if ranges is None:
        ranges = default_ranges(env_id)
    if ranges is not None:
        if len(ranges) != ndim:
            raise ValueError(
                f"ranges must have {ndim} entries (one per dimension); got {len(ranges)}"
            )
        for d, r in enumerate(ranges):
            if r is not None:
                lo, hi = float(r[0]), float(r[1])
                if lo >= hi:
                    raise ValueError(f"ranges[{d}] must have low < high; got ({lo}, {hi})")
                low[d], high[d] = lo, hi
    for d in range(ndim):
        if not (np.isfinite(low[d]) and np.isfinite(high[d])):
            raise ValueError(
                f"dimension {d} of the observation space is unbounded; pass ranges= with a "
                f"(low, high) for it"
            )
    if bins is None:
        bins = default_bins(env_id, ndim)
    if isinstance(bins, (int, np.integer)):
        counts = (int(bins),) * ndim
    else:
        counts = tuple(bins)
        if len(counts) != ndim:
            raise ValueError(f"bins must be an int or have {ndim} entries; got {len(counts)}")
    for c in counts:
        if not isinstance(c, (int, np.integer)) or c < 1:
            raise ValueError(f"bins must be integers >= 1; got {bins!r}")
    return Binning(tuple(low.tolist()), tuple(high.tolist()), tuple(int(c) for c in counts))
