"""Compiled (numba) kernels called from Python stop as Ctrl-C and SIGTERM mean them to.

A signal handler that raises (Python's for Ctrl-C, the SIGTERM one a run installs) can run
while numba's dispatcher is inside a call: the call then returns its result with the error
set, and Python reports that as ``SystemError: ... returned a result with an exception set``,
with the ``KeyboardInterrupt`` at the end of its causes. Everything that meets a stop (the
generation loop's checkpoint, a grid worker's exit) looks for ``KeyboardInterrupt``; a
``SystemError`` would be reported as a failed evaluation instead, and the run's last
generations would be lost. :func:`interruptible` gives the interrupt back.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TypeVar

__all__ = ["interrupt_in", "interruptible"]

F = TypeVar("F", bound=Callable)


def interruptible(kernel: F) -> F:
    """``kernel`` (a compiled function called from Python, not from other compiled code),
    raising the ``KeyboardInterrupt`` a signal handler raised during the call as itself
    rather than as the ``SystemError`` it arrives in. Any other error passes unchanged."""

    @functools.wraps(kernel, updated=())  # not the dispatcher's own __dict__
    def call(*args):
        try:
            return kernel(*args)
        except SystemError as exc:
            stop = interrupt_in(exc)
            if stop is None:
                raise
            raise stop from None

    return call  # type: ignore[return-value]


def interrupt_in(exc: BaseException) -> KeyboardInterrupt | None:
    """The ``KeyboardInterrupt`` at the end of ``exc``'s chain of ``SystemError`` causes, if
    there is one. The chain can be several deep: compiled code that calls back into Python
    (numba's own helpers do) wraps the interrupt once per level."""
    while isinstance(exc, SystemError):
        exc = exc.__cause__
    return exc if isinstance(exc, KeyboardInterrupt) else None
