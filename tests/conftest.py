"""Fixtures shared by the test packages."""

import pytest


@pytest.fixture(scope="session")
def local_ray():
    """A real local Ray instance with 2 CPUs, started for the tests that cover distribution
    (skipped where Ray is not installed) and shut down at the end of the session."""
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


@pytest.fixture(scope="session", autouse=True)
def checkpoint_key(tmp_path_factory):
    """Every test (and every process it starts) signs checkpoints with a key in a temporary
    folder, never with the user's own key."""
    path = tmp_path_factory.mktemp("key") / "checkpoint.key"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("EVORL_DEAP_KEY", str(path))
        yield path
