"""LifeSettings (checked once, one clear error per bad field, picklable) and a population of
one against many on gymnasium rows."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from deap import gp

from evorl_deap.bt import make_pset
from evorl_deap.evolution.evaluate import Newborn, evaluate, evaluate_population
from evorl_deap.evolution.life import LifeSettings, lives
from evorl_deap.learners import DQNLearner, QLearner


@pytest.mark.parametrize("field, value, error, match", [
    ("infancy_episodes", -1, ValueError, r"^infancy_episodes must be an integer >= 0; got -1$"),
    ("infancy_episodes", 2.5, ValueError, r"^infancy_episodes must be an integer >= 0; got 2\.5$"),
    ("infancy_episodes", True, ValueError, r"^infancy_episodes must be an integer >= 0; got True$"),
    ("eval_episodes", 0, ValueError, r"^eval_episodes must be an integer >= 1; got 0$"),
    ("eval_episodes", "5", ValueError, r"^eval_episodes must be an integer >= 1; got '5'$"),
    ("rewardless", 1.5, ValueError, r"^rewardless must be in \[0, 1\]; got 1\.5$"),
    ("rewardless", -0.1, ValueError, r"^rewardless must be in \[0, 1\]; got -0\.1$"),
    ("rewardless", True, TypeError, r"^rewardless must be a number in \[0, 1\]; got True$"),
    ("default_action", 1.0, TypeError, r"^default_action must be an int or None; got 1\.0$"),
    ("env_kwargs", [("is_slippery", False)], TypeError, r"^env_kwargs must be a dict or None"),
])
def test_bad_settings_one_clear_line(field, value, error, match):
    with pytest.raises(error, match=match):
        LifeSettings(**{field: value})


def test_settings_normalise_and_pickle():
    s = LifeSettings(QLearner(bins=4), 0.3, 2.0, 5, None, (3, 3), None, 1, {})
    assert s.infancy_episodes == 2 and isinstance(s.infancy_episodes, int)
    assert s.mask_seed == 0 and s.env_kwargs is None
    t = LifeSettings(DQNLearner(hidden=(8,)), env_kwargs={"is_slippery": False})
    for x in (s, t):
        back = pickle.loads(pickle.dumps(x))
        assert back == x and type(back) is LifeSettings
    with pytest.raises(AttributeError):
        s.rewardless = 0.5


def same_stats(a: dict, b: dict) -> bool:
    """Equal statistics (NaN, the infancy return of EA-only, equals NaN)."""
    return a.keys() == b.keys() and all(
        a[k] == b[k] or (isinstance(a[k], float) and np.isnan(a[k]) and np.isnan(b[k]))
        for k in a)


@pytest.mark.parametrize("learner", [None, QLearner(), DQNLearner(hidden=(8,),
                                                                   learning_starts=5,
                                                                   batch_size=4)],
                         ids=["ea", "q", "dqn"])
def test_a_population_of_one_is_a_member_of_many_on_gym_rows(learner):
    """FrozenLake (slippery: steps draw from each row's stream) has no row physics: every
    individual lives on its own gymnasium instances, so batch and split give the same."""
    env_id = "FrozenLake-v1"
    pset = make_pset(gym.make(env_id), nodes=None if learner else
                     [n for n in make_pset(gym.make(env_id)).bt_spec.nodes if n != "learn"])
    texts = (["learn", "selector(le(x0, 6.0), learn)", "sequence(learn, a2)"] if learner
             else ["a2", "selector(le(x0, 6.0), a1)", "a1"])
    trees = [gp.PrimitiveTree.from_string(t, pset) for t in texts]
    kw = dict(pset=pset, env_id=env_id, learner=learner, rewardless=0.3, infancy_episodes=4,
              eval_episodes=6)
    many = evaluate_population([Newborn(t) for t in trees], [5, 6, 7], **kw)
    for t, seed, res in zip(trees, [5, 6, 7], many):
        ind = Newborn(t)
        assert evaluate(ind, seed=seed, **kw) == res.fitness
        assert same_stats(ind.stats, res.stats)
        if learner is not None:
            for k in res.learned:
                assert np.array_equal(ind.learned[k], res.learned[k]), k
    assert sum(r.stats["eval_steps"] for r in many) > 3 * 6


@pytest.mark.parametrize("learner", [QLearner(), DQNLearner(hidden=(8,))], ids=["q", "dqn"])
def test_lives_of_nobody_and_member_tags(learner):
    """A state that does not fit its learner names its member; a seed count that does not
    fit the newborns is one clear error."""
    pset = make_pset(gym.make("CartPole-v0"))
    s = LifeSettings(learner, infancy_episodes=1, eval_episodes=2)
    assert lives([], [], pset=pset, env_id="CartPole-v0", settings=s) == []
    bad = Newborn(gp.PrimitiveTree.from_string("learn", pset),
                  {"q": np.zeros((2, 2)), "visits": np.zeros((2, 2)), "age": 0.0})
    good = Newborn(gp.PrimitiveTree.from_string("learn", pset))
    with pytest.raises(ValueError) as info:
        lives([good, good, bad], [1, 2, 3], pset=pset, env_id="CartPole-v0", settings=s)
    assert info.value.member == 2
    with pytest.raises(ValueError, match=r"^seeds must have one entry per newborn \(2\); got 1$"):
        lives([good, good], [1], pset=pset, env_id="CartPole-v0", settings=s)
