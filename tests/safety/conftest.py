"""Fixtures of the safety tests: a watchdog, so a test that would hang fails instead."""

from __future__ import annotations

import contextlib
import signal

import pytest


class Hung(Exception):
    """Raised in the main thread by the watchdog when a test overruns its deadline."""


@pytest.fixture
def deadline():
    """``with deadline(seconds): ...`` fails the test with :class:`Hung` after ``seconds``."""

    @contextlib.contextmanager
    def watch(seconds: int):
        def alarm(signum, frame):
            raise Hung(f"still running after {seconds} s: it would have hung")

        old = signal.signal(signal.SIGALRM, alarm)
        signal.alarm(seconds)
        try:
            yield
        finally:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, old)

    return watch
