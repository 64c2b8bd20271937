"""A process pool that cannot hang (evorl_deap/evolution/parallel.py, loop.py)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

import evorl_deap
from evorl_deap.evolution import WorkerError, evolve, make_toolbox
from evorl_deap.evolution.checkpoint import load_checkpoint
from evorl_deap.evolution.parallel import ProcessMap
from evorl_deap.experiments import folder as fs

TINY = dict(population_size=4, infancy_episodes=1, eval_episodes=2)
#: Child processes import this checkout of evorl_deap, wherever they run.
ROOT = os.path.dirname(os.path.dirname(evorl_deap.__file__))


def kill_when_flagged(individual, seed=None, *, inner, flag):
    """An evaluation whose worker kills itself with SIGKILL once ``flag`` exists."""
    if os.path.exists(flag):
        os.kill(os.getpid(), signal.SIGKILL)
    return inner(individual, seed=seed)


def die(x):
    os.kill(os.getpid(), signal.SIGKILL)


def toolbox(flag, workers):
    tb = make_toolbox("CartPole-v0", "q", 0.3, 3, workers=workers, start_method="fork",
                      batched=False, **TINY)
    tb.register("evaluate", kill_when_flagged, inner=tb.evaluate, flag=str(flag))
    return tb


def test_process_map_raises_when_a_worker_dies(deadline):
    with deadline(30), ProcessMap(2, "fork") as pmap:
        with pytest.raises(WorkerError, match="a worker process died"):
            pmap(die, range(4))


def die_halfway_through_a_result(x):
    """Die the way a worker killed while writing a large result dies: holding the result
    queue's write lock, with a header promising a megabyte and only part of it written."""
    import gc
    import struct
    from multiprocessing.queues import SimpleQueue

    queue = next(q for q in gc.get_objects() if isinstance(q, SimpleQueue)
                 and getattr(q, "_writer", None) is not None and not q._writer.closed
                 and q._writer.writable)
    queue._wlock.acquire()
    os.write(queue._writer.fileno(), struct.pack("!i", 1 << 20) + b"\x80" * 1000)
    os.kill(os.getpid(), signal.SIGKILL)


def test_a_worker_killed_mid_result_is_an_error_not_a_hang():
    """The executor's own thread waits forever for the rest of a half-written result; the
    map notices the dead worker, raises, and the process still exits."""
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {ROOT!r}); sys.path.insert(0, {os.path.dirname(__file__)!r})
        from test_pool import die_halfway_through_a_result
        from evorl_deap.evolution import WorkerError
        from evorl_deap.evolution.parallel import ProcessMap

        pmap = ProcessMap(2, "fork")
        start = time.monotonic()
        try:
            pmap(die_halfway_through_a_result, range(2))
        except WorkerError as exc:
            print(f"{{time.monotonic() - start:.1f}}", exc)
        pmap.close()
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=60,
                          env={**os.environ, "PYTHONWARNINGS": "ignore"})
    assert done.returncode == 0, done.stderr.decode()
    seconds, message = done.stdout.decode().split(" ", 1)
    assert "a worker process died" in message and float(seconds) < 10


def test_killed_worker_ends_the_run_with_the_generation_and_an_intact_checkpoint(tmp_path,
                                                                                deadline):
    flag, ckpt = tmp_path / "kill", tmp_path / "ckpt.pkl"
    tb = toolbox(flag, workers=2)
    try:
        with deadline(60), pytest.raises(WorkerError) as info:
            evolve(tb, ngen=3, verbose=False, checkpoint=ckpt,
                   on_generation=lambda gen, pop, log: flag.touch() if gen == 1 else None)
    finally:
        tb.close()
    message = str(info.value)
    assert message.startswith("generation 2 stopped: a worker process died")
    assert f"the checkpoint of generation 1 in {ckpt} is intact" in message
    assert "\n" not in message
    assert load_checkpoint(ckpt)["gen"] == 1

    flag.unlink()
    resumed_tb = toolbox(flag, workers=2)
    serial_tb = toolbox(flag, workers=1)
    try:
        with deadline(60):
            _, resumed, _ = evolve(resumed_tb, ngen=3, verbose=False, checkpoint=ckpt,
                                   resume=True)
            _, whole, _ = evolve(serial_tb, ngen=3, verbose=False)
    finally:
        resumed_tb.close()
    assert resumed == whole


def test_unpicklable_evaluation_is_refused_before_generation_0(tmp_path, deadline):
    tb = make_toolbox("CartPole-v0", "q", 0.3, 3, workers=2, start_method="fork",
                      batched=False, **TINY)
    tb.register("evaluate", lambda ind, seed=None: (0.0,))
    try:
        with deadline(30), pytest.raises(TypeError, match="toolbox.evaluate cannot be sent "
                                         "to worker processes .*workers=1"):
            evolve(tb, ngen=1, verbose=False, checkpoint=tmp_path / "ckpt.pkl")
    finally:
        tb.close()
    assert not (tmp_path / "ckpt.pkl").exists()


def test_evaluation_the_workers_cannot_unpickle_is_refused(tmp_path):
    """The issue's case: an evaluation defined in ``__main__`` where spawned workers cannot
    find it; the run ends at once with one line instead of waiting forever."""
    script = tmp_path / "script.py"
    script.write_text(textwrap.dedent("""
        import sys
        from evorl_deap.evolution import evolve, make_toolbox

        if __name__ == "__main__":
            tb = make_toolbox("CartPole-v0", "q", 0.3, 3, workers=2, start_method="spawn",
                              batched=False, population_size=4, infancy_episodes=1,
                              eval_episodes=2)
            inner = tb.evaluate

            def mine(ind, seed=None):
                return inner(ind, seed=seed)

            tb.register("evaluate", mine)
            try:
                evolve(tb, ngen=1, verbose=False)
            except TypeError as exc:
                print(exc, file=sys.stderr)
                sys.exit(2)
            finally:
                tb.close()
    """))
    done = subprocess.run([sys.executable, str(script)], capture_output=True, timeout=120,
                          cwd=tmp_path, env={**os.environ, "PYTHONWARNINGS": "ignore",
                                               "PYTHONPATH": ROOT})
    assert done.returncode == 2, done.stderr.decode()
    assert "toolbox.evaluate cannot be" in done.stderr.decode()


def _children(pid: int) -> list[int]:
    text = open(f"/proc/{pid}/task/{pid}/children").read()
    return [int(c) for c in text.split()]


@pytest.mark.skipif(not os.path.exists(f"/proc/{os.getpid()}/task/{os.getpid()}/children"),
                    reason="needs /proc/<pid>/task/<pid>/children (Linux)")
def test_cli_kill_9_of_a_worker_is_one_line_and_resumable(tmp_path):
    """``kill -9`` of one worker of ``run --workers 2``: exit 2 within seconds, one line
    naming the generation, and ``--resume`` finishes the run."""
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "evorl_deap", "run", "--population", "4", "--infancy", "1",
            "--eval-episodes", "2", "--budget", "40000", "--workers", "2", "--quiet",
            "--no-report", "--out", str(out)]
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    try:
        limit = time.monotonic() + 60
        while not (out / fs.CHECKPOINT).exists() and time.monotonic() < limit:
            time.sleep(0.1)
        workers = []
        while not workers and time.monotonic() < limit:
            workers = _children(proc.pid)
            time.sleep(0.05)
        assert workers, "no worker process found"
        os.kill(workers[0], signal.SIGKILL)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    text = stderr.decode()
    assert proc.returncode == 2, text
    lines = [line for line in text.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in text, text
    assert "stopped: a worker process died" in lines[0] and "--resume" in lines[0]
    gen = load_checkpoint(out / fs.CHECKPOINT)["gen"]
    assert f"the checkpoint of generation {gen} " in lines[0]


PARENT = os.getpid()


class DiesInWorkers:
    """A gymnasium env that kills its process with SIGKILL unless it is the test process."""

    def __new__(cls, *args, **kwargs):
        if os.getpid() != PARENT:
            os.kill(os.getpid(), signal.SIGKILL)
        import gymnasium as gym

        return gym.make("CartPole-v1").unwrapped


def test_grid_worker_death_is_one_error(tmp_path, deadline):
    import gymnasium as gym

    from evorl_deap.experiments.runner import run_grid
    from evorl_deap.experiments.spec import RunConfig

    gym.register("SafetyDiesInWorkers-v0", entry_point=DiesInWorkers, max_episode_steps=50)
    try:
        configs = [RunConfig(env_id="SafetyDiesInWorkers-v0", method="q", seed=s, budget=12,
                             population_size=4, infancy_episodes=1, eval_episodes=2)
                   for s in (0, 1)]
        with deadline(60), pytest.raises(WorkerError, match="a grid worker process died"):
            run_grid(configs, tmp_path / "grid", workers=2)
    finally:
        gym.registry.pop("SafetyDiesInWorkers-v0", None)


def test_the_command_exits_even_when_shutdown_blocks():
    """``entry()`` ends the process with main's status when the interpreter's shutdown
    blocks (here an exit handler that would sleep for an hour)."""
    code = ("import atexit, sys, time; atexit.register(time.sleep, 3600); "
            "from evorl_deap import cli; cli.EXIT_GRACE_SECONDS = 1.0; "
            "sys.argv = ['evorl-deap', '--version']; cli.entry()")
    start = time.monotonic()
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=60)
    assert done.returncode == 0 and b"evorl-deap" in done.stdout
    assert time.monotonic() - start < 30
