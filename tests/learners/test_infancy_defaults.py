"""The DQN and PPO defaults learn within an Evo-RL infancy (small budgets)."""

import gymnasium as gym
import numpy as np
import pytest
from deap import gp

from evorl_deap import evolve, make_pset, make_toolbox
from evorl_deap.evolution.evaluate import Newborn, evaluate, evaluate_population
from evorl_deap.learners import DQNLearner, PPOLearner

SIZES = dict(population_size=6, eval_episodes=5)


@pytest.mark.parametrize("learner, rewardless", [("dqn", 0.0), ("dqn", 0.3), ("ppo", 0.3)])
def test_every_acting_learner_takes_gradient_steps_after_generation_0(learner, rewardless):
    toolbox = make_toolbox("CartPole-v0", learner, rewardless, 3, preset="paper", **SIZES)
    rows = []

    def on_generation(gen, population, logbook):
        rows.append([(ind.stats["learner_transitions"], ind.stats["grad_steps"])
                     for ind in population])

    evolve(toolbox, ngen=2, verbose=False, on_generation=on_generation)
    assert len(rows) == 3
    for gen_rows in rows[1:]:
        acting = [g for t, g in gen_rows if t > 0]
        assert acting, "some learner must act"
        # An instinct that claims every step leaves its learner nothing to learn from.
        assert all(g > 0 for g in acting), gen_rows
        assert all(g == 0 for t, g in gen_rows if t == 0)


@pytest.mark.parametrize("cfg", [DQNLearner(hidden=(16,)),
                                 PPOLearner(hidden=(16,), n_steps=64, batch_size=32)],
                         ids=["dqn", "ppo"])
def test_batched_and_per_individual_infancies_count_the_same_gradient_steps(cfg):
    pset = make_pset(gym.make("CartPole-v0"))
    trees = ["learn", "selector(sequence(gt(x3, 0.3), a1), learn)", "a0"]
    newborns = [Newborn(gp.PrimitiveTree.from_string(t, pset)) for t in trees]
    results = evaluate_population(newborns, [1, 2, 3], pset=pset, env_id="CartPole-v0",
                                  learner=cfg, rewardless=0.3, infancy_episodes=3,
                                  eval_episodes=2)
    for nb, seed, res in zip(newborns, [1, 2, 3], results):
        evaluate(nb, pset, "CartPole-v0", cfg, 0.3, 3, 2, seed=seed)
        assert res.stats["grad_steps"] == nb.stats["grad_steps"]
        assert res.stats["learner_transitions"] == nb.stats["learner_transitions"]
    assert results[2].stats["learner_transitions"] == 0  # "a0" never asks its learner
    assert results[2].stats["grad_steps"] == 0
    assert results[0].stats["grad_steps"] > 0


def test_dqn_default_takes_gradient_steps_from_its_first_stored_transition():
    cfg = DQNLearner()
    assert cfg.learning_starts == 0
    space = gym.spaces.Box(-1, 1, (4,), np.float32)
    agent = cfg.build(space, gym.spaces.Discrete(2), seed=0)
    o = np.zeros(4, np.float32)
    agent.observe(o, 0, 1.0, o, 0.99, False)
    assert agent.grad_steps == cfg.gradient_steps
