"""Compiled kernels stop as Ctrl-C means them to: a signal during a numba call is a
``KeyboardInterrupt``, not the ``SystemError`` numba's dispatcher returns it in."""

from __future__ import annotations

import signal
import time

import numpy as np
import pytest

from evorl_deap.envs.cartpole import CartPolePhysics
from evorl_deap.kernels import interrupt_in, interruptible


def _wrapped(depth: int) -> SystemError:
    """A ``SystemError`` over ``depth`` more of them over a ``KeyboardInterrupt``, as numba
    leaves a signal handler's interrupt."""
    exc: BaseException = KeyboardInterrupt()
    for _ in range(depth + 1):
        outer = SystemError("returned a result with an exception set")
        outer.__cause__ = exc
        exc = outer
    return exc


@pytest.mark.parametrize("depth", [0, 1, 3])
def test_the_interrupt_at_the_end_of_the_causes_comes_back(depth):
    exc = _wrapped(depth)
    stop = interrupt_in(exc)
    assert isinstance(stop, KeyboardInterrupt)

    def kernel(x):
        raise exc

    with pytest.raises(KeyboardInterrupt) as info:
        interruptible(kernel)(1)
    assert info.value is stop


@pytest.mark.parametrize("error", [SystemError("a real one"), ValueError("x")])
def test_other_errors_pass_unchanged(error):
    def kernel():
        raise error

    assert interrupt_in(error) is None
    with pytest.raises(type(error)) as info:
        interruptible(kernel)()
    assert info.value is error


def test_a_wrapped_kernel_returns_what_it_returns():
    def kernel(a, b):
        """doc"""
        return a + b

    call = interruptible(kernel)
    assert call(2, 3) == 5 and call.__name__ == "kernel" and call.__doc__ == "doc"


def test_a_signal_during_a_real_kernel_is_a_keyboard_interrupt():
    """SIGALRM, handled as Ctrl-C is, fires while CartPole's batched step (a numba kernel)
    runs over many rows: what reaches the caller is ``KeyboardInterrupt`` every time."""
    physics = CartPolePhysics()
    cols = np.zeros((4, 200_000))
    actions = np.zeros(200_000, dtype=np.int64)
    physics.step_cols(cols, actions)  # compiled before the clock starts

    def stop(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGALRM, stop)
    try:
        for delay in (0.0005, 0.001, 0.002, 0.004):
            # Armed inside the block: on a loaded machine it may fire before the loop starts.
            with pytest.raises(KeyboardInterrupt):
                signal.setitimer(signal.ITIMER_REAL, delay)
                deadline = time.monotonic() + 30
                while time.monotonic() < deadline:
                    physics.step_cols(cols, actions)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def test_every_compiled_function_python_calls_is_interruptible():
    """A module-level numba dispatcher left in the package is one only compiled code calls
    (inlined into its callers); the kernels Python calls are all wrapped."""
    import importlib
    import pkgutil

    from numba.core.dispatcher import Dispatcher

    import evorl_deap

    bare = []
    for info in pkgutil.walk_packages(evorl_deap.__path__, "evorl_deap."):
        module = importlib.import_module(info.name)
        bare += [f"{info.name}.{name}" for name, value in vars(module).items()
                 if isinstance(value, Dispatcher)
                 and value.targetoptions.get("inline") != "always"]
    assert bare == []
