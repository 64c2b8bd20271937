"""Re-scoring a run's final agent on seeds no run used (evorl_deap/experiments/rescoring.py)."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils import seeding
from hypothesis import given, settings
from hypothesis import strategies as st

from evorl_deap.evolution.baselines import SilentInstinct
from evorl_deap.evolution.seeding import derive_seed
from evorl_deap.evolution.toolbox import resolve_learner
from evorl_deap.experiments import families, runner
from evorl_deap.experiments import folder as fs
from evorl_deap.experiments.rescoring import (
    RESCORE_EPISODES,
    live_learner,
    rescore,
    rescore_seed,
)
from evorl_deap.learners import load_state

from .conftest import tiny


class SeedLog:
    """Every integer seed given to a numpy generator or a gymnasium env, by phase."""

    def __init__(self, monkeypatch):
        self.phase = "run"
        self.seen: dict[str, set[int]] = {"run": set(), "rescore": set()}
        real_rng, real_np_random = np.random.default_rng, seeding.np_random

        def default_rng(seed=None):
            if isinstance(seed, (int, np.integer)):
                self.seen[self.phase].add(int(seed))
            return real_rng(seed)

        def np_random(seed=None):
            if seed is not None:
                self.seen[self.phase].add(int(seed))
            return real_np_random(seed)

        monkeypatch.setattr(np.random, "default_rng", default_rng)
        monkeypatch.setattr(seeding, "np_random", np_random)
        real_rescore = families.rescore

        def rescoring(*args, **kwargs):
            self.phase = "rescore"
            try:
                return real_rescore(*args, **kwargs)
            finally:
                self.phase = "run"

        monkeypatch.setattr(families, "rescore", rescoring)


@pytest.mark.parametrize("method", ["eq", "ea", "q"])
def test_rescoring_uses_seeds_no_training_or_selection_used(tmp_path, monkeypatch, method):
    log = SeedLog(monkeypatch)
    config = tiny(method=method, rewardless=0.3, seed=2)
    summary = runner.run_one(config, tmp_path, progress=False)
    run, rescored = log.seen["run"], log.seen["rescore"]
    # a maturity seed per evaluation at least, plus the mask's and the training env's
    assert len(run) >= len(fs.read_logbook(tmp_path)) + 2
    assert summary["rescore_seed"] == rescore_seed(2) and rescore_seed(2) in rescored
    assert not run & rescored
    assert summary["rescore_episodes"] == RESCORE_EPISODES


@settings(max_examples=60, deadline=None)
@given(run_seed=st.integers(0, 2**32 - 1),
       coords=st.lists(st.integers(0, 2**32 - 1), min_size=0, max_size=3))
def test_the_rescore_stream_is_not_a_derive_seed_stream(run_seed, coords):
    assert rescore_seed(run_seed) != derive_seed(run_seed, *coords)
    assert rescore_seed(run_seed) != derive_seed(derive_seed(run_seed, *coords), 2)


def test_rescore_seed_is_deterministic_and_per_run():
    assert rescore_seed(0) == rescore_seed(0)
    assert len({rescore_seed(s) for s in range(50)}) == 50
    for bad in (-1, 1.5, "0", True):
        with pytest.raises(ValueError, match="run_seed must be a non-negative integer"):
            rescore_seed(bad)


def test_rebuilt_policy_scores_as_the_live_one(tmp_path):
    """Re-scoring the saved RL-only state with the last evaluation's seed gives that
    evaluation's value: the rebuilt learner acts as the live one did."""
    config = tiny(method="q", rewardless=0.3, seed=1)
    summary = runner.run_one(config, tmp_path, progress=False)
    rows = fs.read_logbook(tmp_path)
    learner = resolve_learner("q", "age")
    live = live_learner(learner, config.env_id, load_state(tmp_path / fs.LEARNED))
    again = rescore(config.env_id, SilentInstinct(), live,
                    seed=derive_seed(config.seed, 3, len(rows) - 1),
                    episodes=config.eval_episodes)
    assert again["final_rescored"] == summary["final_best"]


def test_summary_holds_the_rescored_value(tmp_path):
    summary = runner.run_one(tiny(method="eq", seed=3), tmp_path, progress=False)
    assert {"final_rescored", "final_rescored_sem", "rescore_episodes",
            "rescore_seed"} <= set(summary)
    assert summary["final_rescored_sem"] >= 0.0
    assert 0.0 < summary["final_rescored"] <= 200.0  # CartPole-v0 returns


def test_rescore_needs_at_least_one_episode():
    with pytest.raises(ValueError, match="episodes must be an integer >= 1; got 0"):
        rescore("CartPole-v0", SilentInstinct(), None, seed=0, episodes=0)


def test_live_learner_of_nothing_is_none():
    assert live_learner(None, "CartPole-v0", {"q": np.zeros(2)}) is None
    assert live_learner(resolve_learner("q"), "CartPole-v0", None) is None
