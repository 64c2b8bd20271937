"""A real local Ray instance (2 CPUs), started by the test: Ray runs keep the learned state."""

import numpy as np
import pytest

ray = pytest.importorskip("ray")

from evorl_deap.evolution.parallel import RayMap  # noqa: E402

from .test_loop import run, same_populations  # noqa: E402


@pytest.mark.parametrize("batched", [True, False], ids=["batched", "single"])
def test_ray_gives_the_serial_result(local_ray, tiny_toolbox, batched):
    s_pop, s_log = run(tiny_toolbox(batched=batched))
    tb = tiny_toolbox(batched=batched)
    ray_map = RayMap()
    assert ray_map.workers == 2  # one batch per CPU of the local instance
    tb.register("map", ray_map)
    r_pop, r_log = run(tb)
    assert r_log == s_log
    same_populations(s_pop, r_pop)
    assert all(ind.learned is not None and np.any(ind.learned["visits"]) for ind in r_pop)
