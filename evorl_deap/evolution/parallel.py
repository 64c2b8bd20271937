"""Maps for ``toolbox.map``: serial, a process pool, or Ray.

Every map here returns a list in input order, and sets the learned state and statistics that
the function left on each item back on the caller's item (:mod:`~evorl_deap.evolution.carry`),
so DEAP's stock algorithms keep them too. The evaluation seeds come from the loop, not from
the workers, so the choice of map never changes a run's results.

:class:`ProcessMap` is a ``concurrent.futures.ProcessPoolExecutor``, not a
``multiprocessing.Pool``: when a worker dies (``kill -9``, out of memory) the executor marks
itself broken and every waiting call fails at once, where a ``Pool`` replaces the worker and
waits forever for the task it lost. The failure reaches the caller as :class:`WorkerError`.

One case the executor misses: a worker killed while it writes a large result leaves half a
message in the result pipe, and the executor's manager thread waits for the rest forever. So
a call also watches the workers itself, and after a death the pool is torn down in a way that
lets that thread (and the interpreter) finish.
"""

from __future__ import annotations

import multiprocessing as mp
import pickle
import signal
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from functools import partial

from evorl_deap.evolution.carry import carry_call, write_back

__all__ = ["ProcessMap", "RayMap", "WorkerError", "make_map", "worker_signals"]


class WorkerError(RuntimeError):
    """A worker process died (or its pool broke) before returning its task's result."""


def worker_signals() -> None:
    """Worker initializer of a process pool: Ctrl-C reaches only the main process, which
    checkpoints and stops the pool (no worker tracebacks); SIGTERM ends an idle worker at once,
    whatever handler the process it was forked from had."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _load(payload: bytes) -> None:
    pickle.loads(payload)


class ProcessMap:
    """A process pool as a map; ``start_method`` ``"fork"``, ``"spawn"`` or ``"forkserver"``
    (default: the platform's). Close it (or use ``with``) when done.

    :raises WorkerError: from a call during which a worker process died.
    """

    #: Seconds between checks that every worker is alive while a call waits.
    POLL = 0.2

    def __init__(self, workers: int, start_method: str | None = None):
        if int(workers) != workers or workers < 1:
            raise ValueError(f"workers must be an integer >= 1; got {workers!r}")
        ctx = mp.get_context(start_method)
        self.workers = int(workers)
        self._pool = ProcessPoolExecutor(self.workers, mp_context=ctx,
                                         initializer=worker_signals)

    def __call__(self, fn: Callable, iterable: Iterable) -> list:
        items = list(iterable)
        call = partial(carry_call, fn)
        futures = []
        try:
            futures = [self._pool.submit(call, item) for item in items]
            return write_back(items, self._results(futures))
        except BrokenProcessPool as exc:
            self.terminate()
            raise WorkerError(
                f"a worker process died before returning its result ({exc})"
            ) from None
        finally:
            for f in futures:
                f.cancel()

    def _results(self, futures: list) -> list:
        """The futures' results in order; :class:`BrokenProcessPool` as soon as a worker has
        died, even when the executor itself has not noticed."""
        pending = futures
        while pending:
            done, pending = wait(pending, timeout=self.POLL, return_when=FIRST_EXCEPTION)
            failed = [f for f in futures if f in done and f.exception() is not None]
            if failed:
                raise failed[0].exception()
            if pending and self._a_worker_died():
                raise BrokenProcessPool("a worker process exited while tasks were pending")
        return [f.result() for f in futures]

    def _workers(self) -> list:
        """The executor's worker processes (none once it has shut down)."""
        return list((getattr(self._pool, "_processes", None) or {}).values())

    def _a_worker_died(self) -> bool:
        return any(p.exitcode is not None for p in self._workers())

    def check(self, fn: Callable, what: str = "the evaluation") -> None:
        """Raise ``TypeError`` now, not in the middle of a run, if ``fn`` cannot be sent to
        the workers: it must pickle here and unpickle in a worker process.

        :param what: how the message names ``fn``.
        """
        try:
            payload = pickle.dumps(fn)
        except Exception as exc:
            raise TypeError(
                f"{what} cannot be sent to worker processes ({type(exc).__name__}: {exc}); "
                f"define it at the top level of an importable module, or use workers=1"
            ) from None
        try:
            self._results([self._pool.submit(_load, payload)])
        except BrokenProcessPool as exc:
            self.terminate()
            raise WorkerError(f"a worker process died while loading {what} ({exc})") from None
        except Exception as exc:
            raise TypeError(
                f"{what} cannot be loaded by the worker processes ({type(exc).__name__}: "
                f"{exc}); define it at the top level of an importable module (not in "
                f"__main__ after the pool started), or use workers=1"
            ) from None

    def close(self) -> None:
        self._pool.shutdown(wait=True)

    def terminate(self) -> None:
        """Stop at once: pending tasks are cancelled and the workers killed.

        The executor's call queue is told not to join its feeder thread at exit: after a worker
        died, that thread can be blocked writing a large batch into a pipe nobody reads any
        more, and joining it would keep the process from exiting. Once the workers are gone,
        this process's end of the result pipe is closed too: a manager thread waiting for the
        rest of a message a dying worker began then reads end-of-file and stops.
        """
        procs = self._workers()
        queue = getattr(self._pool, "_call_queue", None)
        results = getattr(self._pool, "_result_queue", None)
        if queue is not None:
            queue.cancel_join_thread()
        self._pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
        for proc in procs:
            proc.join(timeout=5)
        writer = getattr(results, "_writer", None)
        if writer is not None and not writer.closed:
            writer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.terminate() if exc[0] is not None else self.close()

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
