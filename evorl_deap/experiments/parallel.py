"""Where a grid's runs run when not one after the other: side by side in a process pool, or
as Ray tasks on a cluster.

Each function takes the job to run (a picklable module-level function of one argument that
returns a list of ``(name, status)``: one run, or the runs of a lockstep group), the jobs'
arguments, and ``finish(name, status)``, called for each run as its job ends, and optionally
``poll()``, asked every :data:`POLL_SECONDS` while jobs run for runs that have finished before
their job ends (a lockstep group's members, written as each stops). Ctrl-C reaches
only the main process (:func:`sigint_ignored`), which then stops the pool's workers with
SIGTERM. A grid worker running a job takes SIGTERM as Ctrl-C (:func:`terminate_as_interrupt`):
an evolving run writes its last generation before the worker ends (a second SIGTERM, which the
standard library's pool sends the other workers once one has ended, does not cut that write
short); a lockstep group keeps its last checkpoint. Every checkpoint is written atomically, so
a run stopped anywhere resumes.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from evorl_deap.evolution import WorkerError
from evorl_deap.evolution.parallel import worker_signals

__all__ = ["exit_now", "run_in_pool", "run_on_ray", "sigint_ignored", "terminate_as_interrupt"]

#: Seconds a stopped grid waits for its workers to write their checkpoints and end.
STOP_GRACE_SECONDS = 60.0

#: Seconds between two ``poll()`` calls while a grid's jobs run.
POLL_SECONDS = 5.0

Job = Callable[[tuple], list[tuple[str, str]]]
Finish = Callable[[str, str], None]
Poll = Callable[[], list[tuple[str, str]]]


def _finish_polled(poll: Poll | None, finish: Finish) -> None:
    for name, status in poll() if poll is not None else ():
        finish(name, status)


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


def _interrupt(signum, frame) -> None:
    """Raise ``KeyboardInterrupt`` and ignore SIGTERM from then on, once: Python clears a
    signal's pending flag before it calls the handler, so a second SIGTERM that lands before
    the first call has set the ignore (a process pool's, sent as another worker ends) calls
    it again, inside the stop's own ``except``, where it must not raise again and cut the
    checkpoint being written short. The ignore it finds then says the stop is under way."""
    if signal.getsignal(signal.SIGTERM) == signal.SIG_IGN:
        return
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise KeyboardInterrupt


@contextlib.contextmanager
def terminate_as_interrupt():
    """Inside this block SIGTERM (what ``kill`` and job schedulers send) stops the process as
    Ctrl-C does: ``KeyboardInterrupt``, so a run writes its checkpoint and says how to resume.
    Further SIGTERMs are ignored until the block ends, so none cuts that checkpoint short: a
    process pool whose worker has ended sends its other workers one, and a stopping grid
    worker may still be writing its run's (SIGKILL still ends the process). Outside the main
    thread it changes nothing."""
    try:
        old = signal.signal(signal.SIGTERM, _interrupt)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def exit_now(code: int) -> None:
    """End this process at once with status ``code``, its output flushed: no interpreter
    shutdown, so no thread (a process pool's, say) can hold it up."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _stoppable(job: Job, args: tuple) -> list[tuple[str, str]]:
    """``job(args)`` in a grid worker, taking SIGTERM (the main process stopping the pool) as
    Ctrl-C, so that the job's run writes its checkpoint; then the worker ends. It must not
    return: the pool would hand it the next job already queued for it, which would start and
    run on after the main process had gone."""
    with terminate_as_interrupt():
        try:
            return job(args)
        except KeyboardInterrupt:
            exit_now(130)


def run_on_ray(job: Job, jobs: Sequence[tuple], finish: Finish, address: str,
               poll: Poll | None = None) -> None:
    """Each of ``jobs`` as a Ray task on the cluster at ``address`` (``"local"``: start one
    here), finished in the order they end, and what ``poll()`` finds in between."""
    import ray

    if not ray.is_initialized():
        ray.init(address=None if address == "local" else address)
    remote = ray.remote(job)
    pending = {remote.remote(args): args for args in jobs}
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1, timeout=POLL_SECONDS)
        for ref in ready:
            pending.pop(ref)
            for name, status in ray.get(ref):
                finish(name, status)
        _finish_polled(poll, finish)


def run_in_pool(job: Job, jobs: Sequence[tuple], finish: Finish, workers: int,
                poll: Poll | None = None) -> None:
    """Each of ``jobs`` in a pool of ``workers`` processes, finished in the order they end,
    and what ``poll()`` finds in between.

    :raises WorkerError: if a worker process dies (the runs it had resume from their
        checkpoints when the grid runs again).
    """
    with sigint_ignored():
        pool = ProcessPoolExecutor(max_workers=workers, initializer=worker_signals)
    futures = [pool.submit(_stoppable, job, args) for args in jobs]
    try:
        try:
            pending = set(futures)
            while pending:
                done, pending = wait(pending, timeout=POLL_SECONDS,
                                     return_when=FIRST_COMPLETED)
                for fut in done:
                    for name, status in fut.result():
                        finish(name, status)
                _finish_polled(poll, finish)
        except BrokenProcessPool as exc:
            raise WorkerError(
                f"a grid worker process died ({exc}); finished runs are kept and the "
                f"others resume from their checkpoints: run the same command again"
            ) from None
    except BaseException:
        # A busy worker checkpoints its run on SIGTERM (_stoppable), an idle one just ends.
        procs = list(getattr(pool, "_processes", {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            proc.terminate()
        for proc in procs:
            proc.join(STOP_GRACE_SECONDS)
            if proc.is_alive():  # it ignores SIGTERM while it stops: past the grace, kill it
                proc.kill()
        raise
    pool.shutdown()
