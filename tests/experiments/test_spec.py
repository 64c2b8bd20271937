"""RunConfig validation and the paper's grid (evorl_deap/experiments/spec.py)."""

from __future__ import annotations

import pickle

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evorl_deap.experiments.spec import METHODS, RunConfig, expand_grid, load_grid


@pytest.mark.parametrize("kwargs, words", [
    ({"env_id": "Nope-v0"}, "unknown env id"),
    ({"method": "sarsa"}, "method must be one of"),
    ({"rewardless": 1.5}, "rewardless fraction must be in [0, 1]"),
    ({"rewardless": -0.1}, "rewardless fraction must be in [0, 1]"),
    ({"seed": -1}, "seed must be an integer"),
    ({"budget": 0}, "budget must be an integer"),
    ({"budget": 299}, "cannot fit one generation"),
    ({"population_size": 1}, "population must be an integer >= 2"),
    ({"infancy_episodes": 0}, "infancy episodes"),
    ({"eval_episodes": 0}, "eval episodes"),
    ({"preset": "fast"}, "preset must be one of"),
    ({"generations": -1}, "generations must be an integer"),
])
def test_bad_config_names_the_argument(kwargs, words):
    with pytest.raises(ValueError, match=words.replace("[", r"\[").replace("]", r"\]")):
        RunConfig(**kwargs)


@pytest.mark.parametrize("method, cost, family", [
    ("ea", 30, "ea"), ("q", 300, "rl"), ("eq", 300, "evo"), ("dqn", 300, "rl"),
    ("edqn", 300, "evo"), ("ppo", 300, "rl"), ("eppo", 300, "evo"),
])
def test_generation_cost_and_family(method, cost, family):
    config = RunConfig(method=method, budget=3000)
    assert config.generation_cost == cost
    assert config.family == family
    assert config.ngen == 3000 // cost - 1


def test_generations_caps_ngen():
    assert RunConfig(budget=3000, generations=2).ngen == 2
    assert RunConfig(budget=3000, generations=50).ngen == 9


@settings(max_examples=30, deadline=None)
@given(method=st.sampled_from(METHODS), share=st.floats(0, 1), seed=st.integers(0, 10**6),
       budget=st.integers(300, 10**6))
def test_dict_and_pickle_round_trip(method, share, seed, budget):
    config = RunConfig(method=method, rewardless=share, seed=seed, budget=budget)
    assert RunConfig.from_dict(config.to_dict()) == config
    assert pickle.loads(pickle.dumps(config)) == config


def test_from_dict_refuses_unknown_keys():
    with pytest.raises(ValueError, match="unknown run config key"):
        RunConfig.from_dict({**RunConfig().to_dict(), "colour": "blue"})


def test_paper_grid_size():
    runs = expand_grid()
    # CartPole and Acrobot: 6 shares, MountainCar: 4; six learner methods per share, EA-only
    # once per env; 10 trials.
    assert len(runs) == (6 + 6 + 4) * 6 * 10 + 3 * 10
    assert {r.budget for r in runs} == {60_000}
    assert {r.preset for r in runs} == {"paper"}
    assert len({r.name for r in runs}) == len(runs)
    assert all(r.rewardless == 0.0 for r in runs if r.method == "ea")


def test_grid_selection_and_scale():
    runs = expand_grid(scale=0.1, trials=2, envs=["MountainCar-v0"], methods=["eq", "ea"],
                       fractions=[0.0, 0.3, 0.5], preset="lineage")
    assert [(r.method, r.rewardless, r.seed) for r in runs] == [
        ("ea", 0.0, 0), ("ea", 0.0, 1), ("eq", 0.0, 0), ("eq", 0.0, 1),
        ("eq", 0.3, 0), ("eq", 0.3, 1),
    ]
    assert {r.budget for r in runs} == {6000}


@pytest.mark.parametrize("kwargs, words", [
    ({"scale": 0.0}, "scale must be in"),
    ({"scale": 1.5}, "scale must be in"),
    ({"envs": ["Pong-v5"]}, "envs"),
    ({"methods": ["sarsa"]}, "methods"),
    ({"fractions": [2.0]}, "rewardless fraction"),
    ({"fractions": [0.77]}, "holds no runs"),
    ({"trials": 0}, "trials must be"),
    ({"scale": 0.001}, "cannot fit one generation"),
])
def test_bad_grid_selection(kwargs, words):
    with pytest.raises(ValueError, match=words):
        expand_grid(**kwargs)


def test_load_grid_errors(tmp_path):
    with pytest.raises(ValueError, match="cannot read grid spec"):
        load_grid(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_grid(bad)
    partial = tmp_path / "partial.json"
    partial.write_text('{"budget": 10}')
    with pytest.raises(ValueError, match="lacks the key 'trials'"):
        load_grid(partial)


@pytest.mark.parametrize("kwargs, every", [
    ({"method": "q"}, 10),  # the paper's sizes: RL-only scored every 10 of 60,000 episodes
    ({"method": "dqn", "budget": 600}, 10),
    ({"method": "ppo", "population_size": 4, "infancy_episodes": 1, "budget": 12}, 4),
    ({"method": "eq"}, 300),  # Evo-RL and EA-only: once per generation
    ({"method": "ea"}, 30),
])
def test_eval_every(kwargs, every):
    assert RunConfig(**kwargs).eval_every == every


@settings(max_examples=50, deadline=None)
@given(pop=st.integers(2, 40), infancy=st.integers(1, 20), gens=st.integers(1, 30))
def test_rl_only_is_scored_at_least_every_10_episodes(pop, infancy, gens):
    config = RunConfig(method="q", population_size=pop, infancy_episodes=infancy,
                       budget=pop * infancy * gens)
    assert 1 <= config.eval_every <= 10
    assert config.eval_every <= config.generation_cost


def test_env_and_learner_settings_round_trip_through_json():
    import json

    config = RunConfig(env_id="FrozenLake-v1", method="edqn",
                       env_kwargs={"is_slippery": False, "map_name": "4x4"}, bins=[4],
                       learner_kwargs={"hidden": (8, 8), "obs_encoding": "one_hot"})
    assert config.bins == (4,) and config.learner_kwargs["hidden"] == [8, 8]
    again = RunConfig.from_dict(json.loads(json.dumps(config.to_dict())))
    assert again == config and again.name == config.name
    assert config.toolbox_kwargs == {"env_kwargs": {"is_slippery": False, "map_name": "4x4"},
                                     "bins": (4,), "learner_kwargs": {"hidden": [8, 8],
                                                                      "obs_encoding": "one_hot"}}


def test_older_run_folders_without_the_new_keys_still_load():
    data = RunConfig().to_dict()
    for key in ("env_kwargs", "bins", "learner_kwargs"):
        data.pop(key)
    assert RunConfig.from_dict(data) == RunConfig()
    assert RunConfig().name == "CartPole-v0-eq-r30-paper-s0"
    # the preset "lineage" was called "default" before it stopped being the default
    renamed = {**data, "preset": "default"}
    assert RunConfig.from_dict(renamed) == RunConfig(preset="lineage")
    with pytest.raises(ValueError, match="the preset 'default' is now called 'lineage'"):
        RunConfig(preset="default")


def test_settings_change_the_name_and_module_ids_make_folder_names():
    base = RunConfig(env_id="FrozenLake-v1")
    names = {base.name,
             RunConfig(env_id="FrozenLake-v1", env_kwargs={"is_slippery": False}).name,
             RunConfig(env_id="FrozenLake-v1", env_kwargs={"is_slippery": True}).name,
             RunConfig(env_id="FrozenLake-v1", bins=3).name}
    assert len(names) == 4 and all(n.startswith("FrozenLake-v1-eq-r30-paper-s0") for n in names)
    custom = RunConfig(env_id="tests.envs_beyond.gridworld:GridWorld-v0")
    assert ":" not in custom.name and "/" not in custom.name


@pytest.mark.parametrize("kwargs, words", [
    ({"env_id": "no_such_module:X-v0"}, "cannot import module 'no_such_module'"),
    ({"env_kwargs": {"max_episode_steps": 0}}, "max_episode_steps must be an integer >= 1"),
    ({"env_kwargs": {"x": object()}}, "env_kwargs values must be JSON values"),
    ({"env_kwargs": {"not an identifier": 1}}, "env_kwargs keys must be identifiers"),
    ({"bins": 0}, "bins must be an integer >= 1"),
    ({"bins": [4, "a"]}, "bins must be an integer >= 1"),
    ({"method": "ea", "learner_kwargs": {"gamma": 0.9}}, "method 'ea' has none"),
    ({"method": "eq", "learner_kwargs": {"obs_encoding": "auto"}},
     r"unknown QLearner field\(s\) \['obs_encoding'\]"),
])
def test_bad_env_and_learner_settings_name_the_argument(kwargs, words):
    with pytest.raises(ValueError, match=words):
        RunConfig(**kwargs)
