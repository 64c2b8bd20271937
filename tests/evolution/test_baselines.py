import numpy as np
import pytest

from evorl_deap.evolution.baselines import SilentInstinct, ea_only, rl_only


def test_ea_only_respects_the_budget_exactly():
    _, log, hof = ea_only("CartPole-v0", budget=20, seed=0, population_size=4, eval_episodes=3)
    assert log.select("episodes") == [4, 8, 12, 16, 20]
    assert hof[0].learned is None


def test_rl_only_respects_the_budget_exactly_and_shares_columns():
    state, log = rl_only("CartPole-v0", "q", budget=7, rewardless=0.3, seed=0, eval_every=3,
                         eval_episodes=3)
    assert log.select("episodes") == [3, 6, 7]
    assert float(state["age"]) == 7.0
    assert set(log[0]) >= {"gen", "nevals", "episodes", "steps", "eval_steps"}
    assert log.chapters["fitness"].select("max") == log.chapters["fitness"].select("avg")
    assert log.chapters["instinct"].select("avg") == [0.0, 0.0, 0.0]


def test_rl_only_same_seed_same_result():
    a, la = rl_only("CartPole-v0", "q", budget=4, seed=2, eval_every=2, eval_episodes=2)
    b, lb = rl_only("CartPole-v0", "q", budget=4, seed=2, eval_every=2, eval_episodes=2)
    assert la == lb
    np.testing.assert_array_equal(a["q"], b["q"])


def test_silent_instinct_claims_nothing():
    acts, claimed = SilentInstinct().batch(np.zeros((3, 4)))
    assert SilentInstinct()(np.zeros(4)) is None
    assert not claimed.any() and (acts == -1).all()


@pytest.mark.parametrize("kwargs", [dict(budget=0), dict(eval_every=0), dict(learner=None)])
def test_rl_only_bad_input(kwargs):
    args = dict(learner="q", budget=3)
    args.update(kwargs)
    with pytest.raises(ValueError):
        rl_only("CartPole-v0", **args)


def test_rl_only_passes_its_keywords_to_the_lockstep_and_refuses_unknown_ones():
    with pytest.raises(TypeError, match="eval_evry"):
        rl_only("CartPole-v0", "q", 3, eval_evry=1)
    _, log = rl_only("CartPole-v0", "q", 4, 0.3, 1, eval_every=2, eval_episodes=2)
    assert [row["episodes"] for row in log] == [2, 4]


class _StopAfter:
    """An ``on_eval`` callback that interrupts the run after ``n`` evaluations."""

    def __init__(self, n):
        self.n = n
        self.points = []

    def __call__(self, point, logbook):
        self.points.append(point)
        if len(self.points) >= self.n:
            raise KeyboardInterrupt


@pytest.mark.parametrize("learner", ["q", "dqn", "ppo"])
def test_rl_only_interrupted_and_resumed_equals_uninterrupted(tmp_path, learner):
    kw = dict(budget=9, rewardless=0.3, seed=1, eval_every=3, eval_episodes=2)
    ref_state, ref_log = rl_only("CartPole-v0", learner, **kw)
    ckpt = tmp_path / "rl.ckpt"
    stop = _StopAfter(2)
    with pytest.raises(KeyboardInterrupt):
        rl_only("CartPole-v0", learner, checkpoint=ckpt, on_eval=stop, **kw)
    assert stop.points == [0, 1] and ckpt.exists()
    seen = []
    state, log = rl_only("CartPole-v0", learner, checkpoint=ckpt, resume=True,
                         on_eval=lambda p, lb: seen.append(p), **kw)
    assert seen == [2]
    assert log == ref_log
    assert state.keys() == ref_state.keys()
    for k in state:
        np.testing.assert_array_equal(state[k], ref_state[k])


def test_rl_only_refuses_a_checkpoint_of_other_settings(tmp_path):
    from evorl_deap.evolution.checkpoint import CheckpointError

    ckpt = tmp_path / "rl.ckpt"
    rl_only("CartPole-v0", "q", budget=2, seed=0, eval_every=2, eval_episodes=1, checkpoint=ckpt)
    with pytest.raises(CheckpointError, match="another configuration"):
        rl_only("CartPole-v0", "q", budget=4, seed=0, eval_every=2, eval_episodes=1,
                checkpoint=ckpt, resume=True)


def test_rl_only_resume_needs_a_checkpoint_and_a_callable_hook():
    with pytest.raises(ValueError, match="checkpoint"):
        rl_only("CartPole-v0", "q", budget=2, resume=True)
    with pytest.raises(TypeError, match="on_eval"):
        rl_only("CartPole-v0", "q", budget=2, on_eval=3)


def test_rl_only_evaluates_every_10_episodes_by_default():
    _, log = rl_only("CartPole-v0", "q", budget=35, seed=0, eval_episodes=2)
    assert log.select("episodes") == [10, 20, 30, 35]


@pytest.mark.parametrize("learner", ["q", "dqn", "ppo"])
def test_rl_only_learned_state_does_not_depend_on_eval_every(learner):
    kw = dict(budget=12, rewardless=0.3, seed=4, eval_episodes=2)
    states = [rl_only("CartPole-v0", learner, eval_every=every, **kw)[0] for every in (12, 5, 1)]
    for other in states[1:]:
        assert other.keys() == states[0].keys()
        for k in other:
            np.testing.assert_array_equal(other[k], states[0][k])


def test_rl_only_checkpoints_every_k_evaluations_and_resumes_from_the_last(tmp_path):
    kw = dict(budget=10, rewardless=0.3, seed=1, eval_every=2, eval_episodes=2)
    ref_state, ref_log = rl_only("CartPole-v0", "q", **kw)
    ckpt = tmp_path / "rl.ckpt"
    stop = _StopAfter(3)
    with pytest.raises(KeyboardInterrupt):
        rl_only("CartPole-v0", "q", checkpoint=ckpt, checkpoint_every=2, on_eval=stop, **kw)
    seen = []
    state, log = rl_only("CartPole-v0", "q", checkpoint=ckpt, checkpoint_every=2, resume=True,
                         on_eval=lambda p, lb: seen.append(p), **kw)
    assert seen == [2, 3, 4]  # the checkpoint after evaluation 1; evaluation 2 is done again
    assert log == ref_log
    np.testing.assert_array_equal(state["q"], ref_state["q"])


def test_rl_only_bad_checkpoint_every():
    with pytest.raises(ValueError, match="checkpoint_every must be an integer >= 1; got 0"):
        rl_only("CartPole-v0", "q", budget=3, checkpoint_every=0)


def test_ea_only_passes_toolbox_and_loop_keywords_through():
    pop, logbook, hof = ea_only("CartPole-v0", 8, 0, max_size=10, population_size=4,
                                eval_episodes=2, elitism=1)
    assert len(logbook) == 2 and all(len(ind) <= 10 for ind in pop)
    with pytest.raises(TypeError, match=r"unknown keyword argument\(s\) \['max_sise'\]"):
        ea_only("CartPole-v0", 8, 0, max_sise=10)
