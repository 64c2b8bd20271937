"""A stopping grid's checkpoints survive a second SIGTERM: the standard library's process
pool sends one to every other worker once one of them has ended, and a worker may still be
writing its run's checkpoint then."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

POOL_SCRIPT = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from evorl_deap.experiments.parallel import run_in_pool, terminate_as_interrupt

    OUT = Path(sys.argv[1])

    def job(args):
        index, save_seconds = args
        try:
            (OUT / f"running_{index}").touch()
            while True:
                time.sleep(0.05)
        except KeyboardInterrupt:
            time.sleep(save_seconds)  # the run writing its checkpoint
            (OUT / f"saved_{index}").touch()
            raise

    if __name__ == "__main__":
        with terminate_as_interrupt():
            try:
                run_in_pool(job, [(0, 0.0), (1, 1.5)], lambda name, status: None, 2)
            except KeyboardInterrupt:
                sys.exit(130)
""")


def _wait_for(paths, seconds):
    deadline = time.monotonic() + seconds
    while not all(p.exists() for p in paths) and time.monotonic() < deadline:
        time.sleep(0.05)
    return all(p.exists() for p in paths)


def _stop_grid(tmp_path, script, timeout):
    """Run ``script`` (a grid of two pool workers writing into ``out``), send it SIGTERM once
    both workers run: ``(out, return code, stderr, seconds from the signal to the end)``."""
    path = tmp_path / "grid.py"
    path.write_text(script)
    out = tmp_path / "out"
    out.mkdir()
    proc = subprocess.Popen([sys.executable, str(path), str(out)], stderr=subprocess.PIPE)
    try:
        assert _wait_for([out / "running_0", out / "running_1"], 60)
        proc.send_signal(signal.SIGTERM)
        started = time.monotonic()
        _, stderr = proc.communicate(timeout=timeout)
    finally:
        proc.kill()
    return out, proc.returncode, stderr.decode(), time.monotonic() - started


def test_a_slow_checkpoint_is_written_though_the_pool_sends_a_second_sigterm(tmp_path):
    """Worker 0 saves at once and ends; the pool, finding it gone, sends worker 1 a second
    SIGTERM while worker 1 still saves (1.5 s): worker 1's save must finish."""
    out, code, stderr, _ = _stop_grid(tmp_path, POOL_SCRIPT, 60)
    assert code == 130, stderr
    assert (out / "saved_0").exists()
    assert (out / "saved_1").exists(), stderr


CHILD_SCRIPT = textwrap.dedent("""
    import os, signal, sys, time
    from pathlib import Path
    from evorl_deap.experiments.parallel import terminate_as_interrupt

    OUT = Path(sys.argv[1])
    with terminate_as_interrupt():
        try:
            (OUT / "ready").touch()
            while True:
                time.sleep(0.05)
        except KeyboardInterrupt:
            (OUT / "saving").touch()
            time.sleep(1.0)
            (OUT / "saved").touch()
    # The block is over: SIGTERM has its old meaning again.
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
    sys.exit(130)
""")


def test_after_the_first_sigterm_further_ones_wait_for_the_block_to_end(tmp_path):
    script = tmp_path / "child.py"
    script.write_text(CHILD_SCRIPT)
    proc = subprocess.Popen([sys.executable, str(script), str(tmp_path)],
                            stderr=subprocess.PIPE)
    try:
        assert _wait_for([tmp_path / "ready"], 60)
        proc.send_signal(signal.SIGTERM)
        assert _wait_for([tmp_path / "saving"], 30)
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 130, stderr.decode()
    assert Path(tmp_path / "saved").exists()


def test_a_worker_still_stopping_after_the_grace_is_killed(tmp_path):
    """A worker that ignores further SIGTERMs while it stops cannot hold the grid up: past the
    grace period (shortened here to 0.5 s) it is killed, its save unfinished."""
    script = POOL_SCRIPT.replace("[(0, 0.0), (1, 1.5)]", "[(0, 0.0), (1, 30.0)]").replace(
        "from evorl_deap.experiments.parallel import run_in_pool, terminate_as_interrupt",
        "from evorl_deap.experiments import parallel\n"
        "from evorl_deap.experiments.parallel import run_in_pool, terminate_as_interrupt\n"
        "parallel.STOP_GRACE_SECONDS = 0.5")
    out, code, stderr, seconds = _stop_grid(tmp_path, script, 20)
    assert code == 130, stderr
    assert seconds < 15
    assert (out / "saved_0").exists() and not (out / "saved_1").exists()


def test_a_second_sigterm_seen_before_the_ignore_took_hold_does_not_stop_the_stop():
    """Python clears a signal's pending flag before it calls the handler, so a second SIGTERM
    that lands after that but before the handler set the ignore (a pool's, sent as another
    worker ends) makes a second call, which comes while the stop writes its checkpoint: only
    the first call raises."""
    from evorl_deap.experiments.parallel import terminate_as_interrupt

    with terminate_as_interrupt():
        handler = signal.getsignal(signal.SIGTERM)
        with pytest.raises(KeyboardInterrupt):
            handler(signal.SIGTERM, None)
        assert signal.getsignal(signal.SIGTERM) == signal.SIG_IGN
        try:
            handler(signal.SIGTERM, None)  # the late second delivery
        except KeyboardInterrupt:
            pytest.fail("a second call of the handler raised again")
    with terminate_as_interrupt():  # a new block stops on its first SIGTERM again
        with pytest.raises(KeyboardInterrupt):
            signal.getsignal(signal.SIGTERM)(signal.SIGTERM, None)
