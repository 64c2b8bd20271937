"""``benchmarks/protocol.py``'s floors: the least finished runs could cost, per cell and table."""

from __future__ import annotations

import pytest

from benchmarks.protocol import dqn_products, floors

GRID = {"tables": [{"name": "table1", "methods": ["ea", "q"]},
                   {"name": "table2", "methods": ["dqn"]}]}


def _run(steps: int, eval_steps: int, wall: float) -> tuple[None, dict]:
    return None, {"steps": steps, "eval_steps": eval_steps, "wall_seconds": wall}


def test_a_floor_is_env_steps_at_the_step_rate_plus_dqn_transitions_at_the_products():
    finished = {("E", "q"): [_run(100, 900, 3600.0), _run(300, 700, 3600.0)],
                ("E", "dqn"): [_run(1000, 800, 7200.0)]}
    # 3,600 env steps an hour; 2 s of gradient products a DQN transition.
    out = floors(GRID, finished, {"E": 1.0}, {"E": 2.0}, workers=1)
    q, dqn = (next(c for c in out["cells"] if c["method"] == m) for m in ("q", "dqn"))
    assert q["env_steps"] == 2000 and q["floor_core_hours"] == pytest.approx(2000 / 3600, 1e-3)
    assert q["core_hours"] == 2.0 and q["over_floor"] == pytest.approx(3.6, abs=0.01)
    # Only RL-only DQN adds its transitions (training steps, not evaluation) at the products.
    assert dqn["floor_core_hours"] == pytest.approx((1800 + 1000 * 2.0) / 3600, 1e-3)
    assert out["tables"]["table1"]["target_core_hours"] == 2.0  # 2 h on 1 worker


def test_a_table_whose_floor_is_above_the_targets_core_hours_says_so():
    finished = {("E", "q"): [_run(2 * 3600, 0, 1.0)], ("E", "dqn"): [_run(3600, 0, 1.0)]}
    one = floors(GRID, finished, {"E": 1.0}, {"E": 0.0}, workers=1)["tables"]
    assert one["table1"]["floor_core_hours"] == 2.0 and not one["table1"]["floor_above_target"]
    slower = floors(GRID, finished, {"E": 0.5}, {"E": 0.0}, workers=1)["tables"]
    assert slower["table1"]["floor_above_target"]  # 4 core-hours against 2
    assert not slower["table2"]["floor_above_target"]  # 2 against 6
    assert not floors(GRID, finished, {"E": 0.5}, {"E": 0.0}, workers=2)["tables"][
        "table1"]["floor_above_target"]  # 4 against 2 h on 2 workers


def test_the_dqn_products_count_the_grids_network_and_take_time():
    products = dqn_products("CartPole-v0", members=2, reps=1)
    # 4-64-64-2, minibatches of 32: online and target forward and the weights' backward for
    # every layer, the inputs' backward for all but the first.
    flop = 2 * 32 * (4 * 64 * 3 + 64 * 64 * 4 + 64 * 2 * 4)
    assert products["mflop_per_gradient_step"] == round(flop / 1e6, 3)
    assert products["seconds_per_transition"] > 0
