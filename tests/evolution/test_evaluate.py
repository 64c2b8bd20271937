import random

import gymnasium as gym
import numpy as np
import pytest
from deap import gp

from evorl_deap.bt import make_pset
from evorl_deap.envs import DEFAULT_RANGES
from evorl_deap.evolution.evaluate import evaluate
from evorl_deap.evolution.toolbox import EvoRLIndividual
from evorl_deap.learners import QLearner


@pytest.fixture(scope="module")
def pset():
    return make_pset(gym.make("CartPole-v0"))


def agent(text, pset):
    return EvoRLIndividual(gp.PrimitiveTree.from_string(text, pset))


def test_sets_learned_state_and_stats(pset):
    ind = agent("learn", pset)
    fit = evaluate(ind, pset=pset, env_id="CartPole-v0", learner=QLearner(), rewardless=0.3,
                   infancy_episodes=3, eval_episodes=5, seed=1)
    assert isinstance(fit, tuple) and len(fit) == 1
    assert ind.learned is not None and ind.learned["q"].shape[1] == 2
    assert float(ind.learned["age"]) == 3.0
    s = ind.stats
    assert s["train_episodes"] == 3 and s["eval_episodes"] == 5
    assert s["train_steps"] > 0 and s["eval_steps"] > 0
    assert s["fitness"] == fit[0] and s["solved"] == (fit[0] >= 195.0)
    assert np.isfinite(s["infancy_return"])


def test_instinct_ratio_is_one_for_a_tree_claiming_everything(pset):
    ind = agent("a1", pset)
    evaluate(ind, pset=pset, env_id="CartPole-v0", learner=QLearner(), infancy_episodes=2,
             eval_episodes=4, seed=0)
    assert ind.stats["instinct_ratio"] == 1.0
    # The learner was never asked, so nothing was learned.
    assert not ind.learned["visits"].any()


def test_instinct_ratio_is_zero_for_learn(pset):
    ind = agent("learn", pset)
    evaluate(ind, pset=pset, env_id="CartPole-v0", learner=QLearner(), infancy_episodes=2,
             eval_episodes=4, seed=0)
    assert ind.stats["instinct_ratio"] == 0.0


def test_inherited_state_is_the_starting_point(pset):
    ind = agent("learn", pset)
    evaluate(ind, pset=pset, env_id="CartPole-v0", learner=QLearner(), infancy_episodes=2,
             eval_episodes=2, seed=0)
    first_age = float(ind.learned["age"])
    evaluate(ind, pset=pset, env_id="CartPole-v0", learner=QLearner(), infancy_episodes=2,
             eval_episodes=2, seed=1)
    assert float(ind.learned["age"]) == first_age + 2


def test_same_seed_same_result(pset):
    a, b = agent("learn", pset), agent("learn", pset)
    kw = dict(pset=pset, env_id="CartPole-v0", learner=QLearner(), rewardless=0.3,
              infancy_episodes=3, eval_episodes=4, seed=5)
    assert evaluate(a, **kw) == evaluate(b, **kw)
    np.testing.assert_array_equal(a.learned["q"], b.learned["q"])


def test_ea_only_has_no_learned_state_and_counts_one_episode(pset):
    ind = agent("selector(sequence(gt(x3, 0.0), a1), a0)", pset)
    fit = evaluate(ind, pset=pset, env_id="CartPole-v0", learner=None, eval_episodes=5, seed=0)
    assert ind.learned is None
    assert ind.stats["train_episodes"] == 1 and ind.stats["train_steps"] == 0
    assert fit[0] > 100  # a balancing rule on the pole's angular velocity


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(infancy_episodes=-1), "infancy_episodes"),
        (dict(eval_episodes=0), "eval_episodes"),
        (dict(rewardless=1.5), "rewardless"),
    ],
)
def test_bad_input(pset, kwargs, match):
    with pytest.raises(ValueError, match=match):
        evaluate(agent("learn", pset), pset=pset, env_id="CartPole-v0", learner=QLearner(),
                 **kwargs)


class NaNCartPole(gym.Wrapper):
    def __init__(self, **kwargs):
        super().__init__(gym.make("CartPole-v1", **kwargs).unwrapped)
        self._t = 0

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        self._t += 1
        if self._t > 3:
            obs = obs.copy()
            obs[1] = np.nan
        return obs, r, term, trunc, info


gym.register("NaNCartPole-v0", entry_point=NaNCartPole, max_episode_steps=50)


@pytest.mark.parametrize("learner", [QLearner(), None])
def test_nan_observation_is_a_clear_error(learner):
    ranges = DEFAULT_RANGES["CartPole"]
    pset = make_pset(gym.make("NaNCartPole-v0"), ranges=ranges)
    with pytest.raises(ValueError, match="NaN observation"):
        evaluate(agent("learn", pset), pset=pset, env_id="NaNCartPole-v0", learner=learner,
                 infancy_episodes=2, eval_episodes=2, seed=0, ranges=ranges)


def unseeded(pset):
    """Two evaluations without a seed (as DEAP's stock algorithms call): fitness and
    learned Q-tables."""
    out = []
    for _ in range(2):
        ind = agent("learn", pset)
        fit = evaluate(ind, pset=pset, env_id="CartPole-v0", learner=QLearner(),
                       infancy_episodes=3, eval_episodes=5)
        out.append((fit, ind.learned["q"].copy()))
    return out


def test_without_a_seed_each_call_sees_new_episodes(pset):
    random.seed(7)
    (fit_a, q_a), (fit_b, q_b) = unseeded(pset)
    assert not np.array_equal(q_a, q_b)


def test_without_a_seed_random_seed_makes_it_repeatable(pset):
    random.seed(7)
    first = unseeded(pset)
    random.seed(7)
    second = unseeded(pset)
    for (fit_a, q_a), (fit_b, q_b) in zip(first, second):
        assert fit_a == fit_b
        np.testing.assert_array_equal(q_a, q_b)


def test_without_a_seed_the_seed_comes_from_random(pset):
    random.seed(7)
    drawn = random.getrandbits(63)
    ind = agent("learn", pset)
    evaluate(ind, pset=pset, env_id="CartPole-v0", learner=QLearner(), infancy_episodes=3,
             eval_episodes=5, seed=drawn)
    random.seed(7)
    twin = agent("learn", pset)
    evaluate(twin, pset=pset, env_id="CartPole-v0", learner=QLearner(), infancy_episodes=3,
             eval_episodes=5)
    np.testing.assert_array_equal(ind.learned["q"], twin.learned["q"])
