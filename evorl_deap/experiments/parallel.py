"""Where a grid's runs run when not one after the other: side by side in a process pool, or
as Ray tasks on a cluster.

Each function takes the job to run (a picklable module-level function of one argument that
returns a list of ``(name, status)``: one run, or the runs of a lockstep group), the jobs'
arguments, and ``finish(name, status)``, called for each run as its job ends. Ctrl-C reaches
only the main process (:func:`sigint_ignored`); it stops the pool's workers mid-run, which is
safe because every run (and every lockstep group) checkpoints atomically.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool

from evorl_deap.evolution import WorkerError

__all__ = ["run_in_pool", "run_on_ray", "sigint_ignored"]

Job = Callable[[tuple], list[tuple[str, str]]]
Finish = Callable[[str, str], None]


@contextlib.contextmanager
def sigint_ignored():
    """Worker processes forked inside this block ignore SIGINT: Ctrl-C reaches only the main
    process, which checkpoints and stops the pool (no worker tracebacks)."""
    try:
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread: nothing to protect
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def run_on_ray(job: Job, jobs: Sequence[tuple], finish: Finish, address: str) -> None:
    """Each of ``jobs`` as a Ray task on the cluster at ``address`` (``"local"``: start one
    here), finished in the order they end."""
    import ray

    if not ray.is_initialized():
        ray.init(address=None if address == "local" else address)
    remote = ray.remote(job)
    pending = {remote.remote(args): args for args in jobs}
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            pending.pop(ref)
            for name, status in ray.get(ref):
                finish(name, status)


def run_in_pool(job: Job, jobs: Sequence[tuple], finish: Finish, workers: int) -> None:
    """Each of ``jobs`` in a pool of ``workers`` processes, finished in the order they end.

    :raises WorkerError: if a worker process dies (the runs it had resume from their
        checkpoints when the grid runs again).
    """
    with sigint_ignored():
        pool = ProcessPoolExecutor(max_workers=workers)
    futures = [pool.submit(job, args) for args in jobs]
    try:
        try:
            for fut in as_completed(futures):
                for name, status in fut.result():
                    finish(name, status)
        except BrokenProcessPool as exc:
            raise WorkerError(
                f"a grid worker process died ({exc}); finished runs are kept and the "
                f"others resume from their checkpoints: run the same command again"
            ) from None
    except BaseException:
        # Every generation is checkpointed atomically, so stopping workers mid-run is safe.
        procs = list(getattr(pool, "_processes", {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            proc.terminate()
        raise
    pool.shutdown()
