"""Runs with settings of their own (a grid's ``learner_kwargs`` and ``variant``), the shipped
zoo grid of strong RL-only baselines, and how reports keep such runs apart."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys

import pytest

from evorl_deap.experiments.lockstep_runs import group_key
from evorl_deap.experiments.report import write_report
from evorl_deap.experiments.results import load_runs, pool
from evorl_deap.experiments.runner import run_one
from evorl_deap.experiments.spec import GRIDS, RunConfig, expand_grid, load_grid
from evorl_deap.experiments.tables import significance
from evorl_deap.learners import DQNLearner, PPOLearner

from .conftest import tiny

#: The rl-baselines3-zoo settings the zoo grid must carry (hyperparams/dqn.yml, ppo.yml).
ZOO_DQN = {
    "CartPole-v0": dict(learning_rate=2.3e-3, batch_size=64, buffer_size=100_000,
                        learning_starts=1000, target_update_interval=10, train_freq=256,
                        gradient_steps=128, epsilon_end=0.04, epsilon_decay_steps=8000),
    "Acrobot-v1": dict(learning_rate=6.3e-4, batch_size=128, buffer_size=50_000,
                       learning_starts=0, target_update_interval=250, train_freq=4,
                       gradient_steps=4, epsilon_end=0.1, epsilon_decay_steps=12_000),
}
ZOO_PPO = {
    "CartPole-v0": dict(gamma=0.98, gae_lambda=0.8, n_steps=8 * 32, batch_size=256,
                        n_epochs=20, learning_rate=1e-3),
    "Acrobot-v1": dict(gamma=0.99, gae_lambda=0.94, n_steps=16 * 256, batch_size=64,
                       n_epochs=4, learning_rate=3e-4),
}


def test_the_zoo_grid_carries_the_zoo_settings():
    runs = expand_grid(load_grid("zoo"))
    assert len(runs) == 2 * 6 * 2 * 10
    assert {r.settings_name for r in runs} == {"paper/zoo"}
    assert all(r.stop_when_solved and r.budget == 60_000 for r in runs)
    for r in runs:
        wanted = (ZOO_DQN if r.method == "dqn" else ZOO_PPO)[r.env_id]
        assert {k: r.learner_kwargs[k] for k in wanted} == wanted, r.name
        cls = DQNLearner if r.method == "dqn" else PPOLearner
        built = cls(**{k: tuple(v) if isinstance(v, list) else v
                       for k, v in r.learner_kwargs.items()})
        assert built.hidden == ((256, 256) if r.method == "dqn" else (64, 64))
        if r.method == "dqn":
            assert built.epsilon_schedule == "steps" and built.weight_init == "uniform"


def test_shipped_grids_load_by_name():
    assert set(GRIDS) == {"paper", "zoo"}
    assert load_grid("paper") == load_grid()
    assert "learner_kwargs" not in load_grid("paper")


@pytest.mark.parametrize("table, message", [
    ({"MountainCar-v0": {"dqn": {}}}, "names env 'MountainCar-v0'"),
    ({"CartPole-v0": {"ea": {}}}, "names method 'ea'"),
    ({"CartPole-v0": {"dqn": [1]}}, "names method 'dqn'"),
    ([1], "must map env ids"),
])
def test_bad_grid_settings_are_one_line(tmp_path, table, message):
    spec = {**load_grid("zoo"), "learner_kwargs": table}
    path = tmp_path / "grid.json"
    path.write_text(json.dumps(spec))
    with pytest.raises(ValueError, match=message):
        load_grid(path)


def test_a_missing_grid_file_names_the_shipped_grids(tmp_path):
    with pytest.raises(ValueError, match="shipped grids: paper, zoo"):
        load_grid(tmp_path / "nope.json")


def test_variant_names_settings_and_is_checked():
    kw = {"learner_kwargs": {"hidden": [32]}}
    plain = tiny(method="dqn", **kw)
    named = tiny(method="dqn", variant="small", **kw)
    assert plain.settings_name.startswith("paper/k") and named.settings_name == "paper/small"
    assert tiny(method="dqn").settings_name == "paper"
    assert named.name != plain.name
    # Runs without a variant keep the folder names they had before variants existed.
    digest = hashlib.sha256(json.dumps({"learner_kwargs": {"hidden": [32]}},
                                       sort_keys=True).encode()).hexdigest()[:6]
    assert plain.name.endswith(f"-k{digest}")
    assert RunConfig.from_dict(named.to_dict()) == named
    assert RunConfig.from_dict({k: v for k, v in plain.to_dict().items()
                                if k != "variant"}) == plain
    with pytest.raises(ValueError, match="lower-case letters"):
        tiny(method="dqn", variant="Zoo Settings", **kw)
    with pytest.raises(ValueError, match="has none of its own"):
        tiny(method="dqn", variant="zoo")


def test_lockstep_keys_hold_list_settings_and_keep_them_apart():
    a = tiny(method="dqn", learner_kwargs={"hidden": [32, 32]})
    b = tiny(method="dqn", learner_kwargs={"hidden": [16]})
    assert group_key(a) == group_key(tiny(method="dqn", seed=3,
                                          learner_kwargs={"hidden": [32, 32]}))
    assert group_key(a) != group_key(b) != group_key(tiny(method="dqn"))


@pytest.fixture(scope="module")
def variant_runs(tmp_path_factory):
    """eq and q at the preset's settings, and q with settings of its own named 'greedy',
    two seeds each."""
    root = tmp_path_factory.mktemp("variants")
    configs = [tiny(method=m, seed=s) for m in ("eq", "q") for s in (0, 1)]
    configs += [tiny(method="q", seed=s, variant="greedy",
                     learner_kwargs={"epsilon_schedule": "constant", "epsilon": 0.0})
                for s in (0, 1)]
    for config in configs:
        run_one(config, root / config.name, progress=False)
    return root


def test_runs_with_own_settings_are_a_cell_and_one_more_baseline(variant_runs, tmp_path):
    cells = pool(load_runs([variant_runs]))
    assert sorted(cells) == [("paper", "CartPole-v0", "eq", 0.3),
                             ("paper", "CartPole-v0", "q", 0.3),
                             ("paper/greedy", "CartPole-v0", "q", 0.3)]
    assert all(c.n == 2 for c in cells.values())
    rows = [r for r in significance(cells) if r["comparison"] == "eq vs q"]
    assert sorted(r["b_preset"] for r in rows) == ["paper", "paper/greedy"]
    write_report([variant_runs], tmp_path / "report")
    text = (tmp_path / "report" / "report.md").read_text()
    assert "* settings paper/greedy: the paper preset with settings of the runs' own" in text
    assert "| paper/greedy | CartPole-v0 | 30% |" in text
    assert (tmp_path / "report" / "convergence_paper_greedy_CartPole-v0.png").exists()
    display = (tmp_path / "report" / "significance_display.csv").read_text()
    assert "eQ-learning vs Q-learning (paper/greedy)," in display


def test_reproduce_status_of_the_zoo_grid(tmp_path):
    done = subprocess.run([sys.executable, "-m", "evorl_deap", "reproduce", "--spec", "zoo",
                           "--status", "--out", str(tmp_path)], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert "CartPole-v0 dqn 0% paper/zoo" in done.stdout
    assert "240 runs in 24 cells" in done.stdout


def test_one_unnamed_settings_set_keeps_the_presets_name(tmp_path):
    """A report of runs that all share one unnamed set of settings (one ``run`` with
    ``--learner-kwargs``) names its cells by the preset; two such sets are told apart."""
    small = [tiny(method="q", seed=s, learner_kwargs={"epsilon": 0.2}) for s in (0, 1)]
    for config in small:
        run_one(config, tmp_path / "a" / config.name, progress=False)
    assert sorted(pool(load_runs([tmp_path / "a"]))) == [("paper", "CartPole-v0", "q", 0.3)]
    other = tiny(method="q", seed=0, learner_kwargs={"epsilon": 0.3})
    run_one(other, tmp_path / "b" / other.name, progress=False)
    keys = sorted(k[0] for k in pool(load_runs([tmp_path])))
    assert keys == sorted([small[0].settings_name, other.settings_name])
    assert all(k.startswith("paper/k") for k in keys)
