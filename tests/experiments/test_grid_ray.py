"""``run_grid`` on a real local Ray instance (2 CPUs, started by the test) matches serial."""

import pytest

ray = pytest.importorskip("ray")

from evorl_deap.experiments import folder as fs  # noqa: E402
from evorl_deap.experiments.runner import run_grid  # noqa: E402

from .conftest import tiny  # noqa: E402


def test_grid_as_ray_tasks_matches_serial_and_skips_finished(local_ray, tmp_path):
    configs = [tiny(method="eq", seed=0), tiny(method="q", seed=1)]
    run_grid(configs, tmp_path / "serial")
    done = []
    status = run_grid(configs, tmp_path / "ray", ray_address="local",
                      on_done=lambda name, st: done.append(name))
    assert status == {c.name: "finished" for c in configs}
    assert sorted(done) == sorted(c.name for c in configs)
    for c in configs:
        assert fs.read_logbook(tmp_path / "serial" / c.name) == \
            fs.read_logbook(tmp_path / "ray" / c.name)
        assert fs.is_finished(tmp_path / "ray" / c.name, c)
    again = run_grid(configs, tmp_path / "ray", ray_address="local")
    assert set(again.values()) == {"skipped (finished before)"}
