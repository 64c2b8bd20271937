"""Maps for ``toolbox.map``: serial, a process pool, or Ray.

Every map here returns a list in input order, and sets the learned state and statistics that
the function left on each item back on the caller's item (:mod:`~evorl_deap.evolution.carry`),
so DEAP's stock algorithms keep them too. The evaluation seeds come from the loop, not from
the workers, so the choice of map never changes a run's results.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Iterable
from functools import partial

from evorl_deap.evolution.carry import carry_call, write_back

__all__ = ["ProcessMap", "RayMap", "make_map"]


class ProcessMap:
    """A ``multiprocessing`` pool as a map; ``start_method`` ``"fork"``, ``"spawn"`` or
    ``"forkserver"`` (default: the platform's). Close it (or use ``with``) when done."""

    def __init__(self, workers: int, start_method: str | None = None):
        if int(workers) != workers or workers < 1:
            raise ValueError(f"workers must be an integer >= 1; got {workers!r}")
        ctx = mp.get_context(start_method)
        self.workers = int(workers)
        self._pool = ctx.Pool(self.workers)

    def __call__(self, fn: Callable, iterable: Iterable) -> list:
        items = list(iterable)
        return write_back(items, self._pool.map(partial(carry_call, fn), items, chunksize=1))

    def close(self) -> None:
        self._pool.close()
        self._pool.join()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self._pool.terminate() if exc[0] is not None else self.close()

    def __getstate__(self):
        raise TypeError("a ProcessMap cannot be pickled; create one per process")


def _apply(fn, item):
    return fn(item)


class RayMap:
    """Ray tasks as a map: one task per item, results in input order; ``workers`` is the
    cluster's CPU count at connection time.

    Connects to ``address`` (e.g. ``"auto"`` or ``"ray://host:10001"``) unless Ray is already
    initialised in this process; with neither, starts a local instance.
    """

    def __init__(self, address: str | None = None, **init_kwargs):
        import ray

        if not ray.is_initialized():
            ray.init(address=address, **init_kwargs)
        self._ray = ray
        #: CPUs of the cluster: the number of batches a batched evaluation is cut into.
        self.workers = max(int(ray.cluster_resources().get("CPU", 1)), 1)
        self._remote = ray.remote(_apply)

    def __call__(self, fn: Callable, iterable: Iterable) -> list:
        items = list(iterable)
        fn_ref = self._ray.put(partial(carry_call, fn))
        return write_back(items, self._ray.get([self._remote.remote(fn_ref, item)
                                                for item in items]))

    def close(self) -> None:
        """Ray stays up for the caller: shut it down with ``ray.shutdown()``."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __getstate__(self):
        raise TypeError("a RayMap cannot be pickled; create one per process")


def make_map(workers: int | None = 1, ray_address: str | None = None,
             start_method: str | None = None):
    """The builtin ``map`` for one worker, else a :class:`ProcessMap` or, with
    ``ray_address``, a :class:`RayMap` (``"local"``: a Ray instance on this machine)."""
    if ray_address is not None:
        return RayMap(None if ray_address == "local" else ray_address)
    if workers is None or workers == 1:
        return map
    return ProcessMap(workers, start_method)
