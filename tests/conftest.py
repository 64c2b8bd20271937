"""Fixtures shared by the test packages."""

import signal

import pytest


@pytest.fixture(scope="module")
def local_ray():
    """A real local Ray instance with 2 CPUs, started for the tests of a module that cover
    distribution (skipped where Ray is not installed) and shut down after them.

    Not kept for the session: the later tests fork process pools, and a child forked from a
    process that holds Ray's threads and its SIGTERM handler (``ray.init`` installs one that
    calls ``sys.exit``) inherits the handler, so a pool's terminate may not end it (a CI run
    hung there). The handler is restored with the shutdown.
    """
    ray = pytest.importorskip("ray")
    sigterm = signal.getsignal(signal.SIGTERM)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()
    signal.signal(signal.SIGTERM, sigterm)


@pytest.fixture(scope="session", autouse=True)
def checkpoint_key(tmp_path_factory):
    """Every test (and every process it starts) signs checkpoints with a key in a temporary
    folder, never with the user's own key."""
    path = tmp_path_factory.mktemp("key") / "checkpoint.key"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("EVORL_DEAP_KEY", str(path))
        yield path
