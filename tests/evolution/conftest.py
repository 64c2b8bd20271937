"""Tiny Evo-RL settings shared by the evolution tests (seconds, not minutes)."""

import pytest

from evorl_deap.evolution.toolbox import make_toolbox

TINY = dict(population_size=6, infancy_episodes=2, eval_episodes=4)


@pytest.fixture
def tiny_toolbox():
    made = []

    def make(learner="q", **kwargs):
        opts = dict(TINY)
        opts.update(kwargs)
        env_id = opts.pop("env_id", "CartPole-v0")
        rewardless = opts.pop("rewardless", 0.3)
        seed = opts.pop("seed", 3)
        tb = make_toolbox(env_id, learner=learner, rewardless=rewardless, seed=seed, **opts)
        made.append(tb)
        return tb

    yield make
    for tb in made:
        tb.close()
