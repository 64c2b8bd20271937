"""The one life loop against an independent reference, and its wiring.

The reference is the library's scalar runner (``learners.train`` on one ``make_env``, its
stream continuing across episodes) followed by a greedy maturity on ``make_vec_env``:
gymnasium's (or our vector env's) own stepping, not the loop's rows.
"""

import pickle
import random
from dataclasses import dataclass
from functools import partial

import gymnasium as gym
import numpy as np
import pytest
from deap import gp

from evorl_deap.bt import compile_bt, gen_bt, make_pset
from evorl_deap.envs import BATCHED_ENV_IDS, make_env, make_vec_env
from evorl_deap.evolution.dispatch import generation_batches, map_workers
from evorl_deap.evolution.evaluate import (
    EvaluationError,
    Newborn,
    evaluate,
    evaluate_chunk,
    evaluate_each,
    evaluate_population,
    maturity,
)
from evorl_deap.evolution.lockstep import PLAIN_FLOAT_ROWS
from evorl_deap.evolution.parallel import ProcessMap
from evorl_deap.evolution.seeding import derive_seed
from evorl_deap.learners import DQNLearner, PPOLearner, QLearner, train

PSETS = {}


def pset_of(env_id):
    if env_id not in PSETS:
        PSETS[env_id] = make_pset(gym.make(env_id))
    return PSETS[env_id]


def trees(env_id, n, seed):
    pset = pset_of(env_id)
    random.seed(seed)
    out = [gp.PrimitiveTree(gen_bt(pset, 1, 4)) for _ in range(n - 2)]
    out += [gp.PrimitiveTree.from_string(t, pset) for t in ("learn", "sequence(learn, a0)")]
    return out


def vector_maturity(instinct, learner, env_id, episodes, seed, default_action, **kwargs):
    """Greedy episodes side by side on ``make_vec_env``, each stopped at its own end."""
    venv = make_vec_env(env_id, episodes, seed=seed, **kwargs)
    obs, _ = venv.reset(seed=seed)
    alive = np.ones(episodes, dtype=bool)
    returns = np.zeros(episodes)
    steps = instinct_steps = 0
    while alive.any():
        actions, claimed = instinct.batch(obs)
        silent = ~claimed & alive
        if silent.any():
            actions[silent] = (default_action if learner is None
                               else learner.act_batch(obs[silent]))
        actions[~alive] = default_action
        steps += int(alive.sum())
        instinct_steps += int((claimed & alive).sum())
        obs, _, terminated, truncated, info = venv.step(actions)
        returns += np.where(alive, info["true_reward"], 0.0)
        alive &= ~(np.asarray(terminated) | np.asarray(truncated))
    venv.close()
    return returns, steps, instinct_steps


def reference(tree, learned, seed, *, pset, env_id, learner, rewardless, infancy_episodes,
              eval_episodes, mask_seed=0, bins=None, ranges=None):
    """The scalar runner (``train``, the infancy env's stream continuing across episodes),
    then :func:`vector_maturity`."""
    inst = compile_bt(tree, pset)
    s_env, s_learner, s_maturity = (derive_seed(0 if seed is None else seed, k)
                                    for k in range(3))
    live, episodes = None, []
    if learner is not None:
        env = make_env(env_id, rewardless, mask_seed=mask_seed, bins=bins, ranges=ranges)
        live = learner.build(env.observation_space, env.action_space, seed=s_learner,
                             binning=env.binning, env_id=env_id)
        if learned is not None:
            live.set_state(learned)
        episodes = train(env, live, infancy_episodes, inst, seed=s_env)
    returns, steps, inst_steps = vector_maturity(inst, live, env_id, eval_episodes, s_maturity,
                                                 pset.bt_spec.default_action, bins=bins,
                                                 ranges=ranges)
    stats = {
        "fitness": float(returns.mean()),
        "instinct_ratio": inst_steps / steps,
        "train_steps": sum(e.steps for e in episodes),
        "eval_steps": steps,
        "infancy_return": (float(np.mean([e.true_return for e in episodes])) if episodes
                           else float("nan")),
    }
    return stats, None if live is None else live.get_state()


def assert_same(result, stats, state, exact_state=True):
    for k, v in stats.items():
        if isinstance(v, float) and np.isnan(v):
            assert np.isnan(result.stats[k]), k
        else:
            assert result.stats[k] == v, k
    if state is None:
        assert result.learned is None
        return
    assert result.learned.keys() == state.keys()
    for k in state:
        if exact_state:
            assert np.array_equal(result.learned[k], state[k]), k
        else:
            np.testing.assert_allclose(result.learned[k], state[k], rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("env_id", BATCHED_ENV_IDS[1:])
@pytest.mark.parametrize("rewardless, mode", [(0.3, "skip"), (0.5, "zero"), (0.0, "skip")])
def test_tabular_q_equals_the_per_individual_path_exactly(env_id, rewardless, mode):
    pset = pset_of(env_id)
    learner = QLearner(rewardless=mode, epsilon_decay_episodes=20.0)
    long_episodes = env_id == "Acrobot-v1"  # 500 steps: keep the per-step reference short
    kw = dict(pset=pset, env_id=env_id, learner=learner, rewardless=rewardless,
              infancy_episodes=1 if long_episodes else 3, eval_episodes=5, mask_seed=1)
    ts = trees(env_id, 4 if long_episodes else 6, 1)
    seeds = [7 * i for i in range(len(ts))]
    results = evaluate_population([Newborn(t) for t in ts], seeds, **kw)
    for t, s, res in zip(ts, seeds, results):
        assert_same(res, *reference(t, None, s, **kw))


def test_inherited_states_and_learner_cells_of_their_own():
    env_id = "CartPole-v0"
    pset = pset_of(env_id)
    learner = QLearner(bins=(3, 3, 6, 6))  # the table's cells differ from the mask's bins
    kw = dict(pset=pset, env_id=env_id, learner=learner, rewardless=0.3, infancy_episodes=2,
              eval_episodes=4)
    ts = trees(env_id, 4, 2)
    first = evaluate_population([Newborn(t) for t in ts], [1, 2, 3, 4], **kw)
    born = [Newborn(t, r.learned) for t, r in zip(ts, first)]
    second = evaluate_population(born, [5, 6, 7, 8], **kw)
    for t, r0, s, r1 in zip(ts, first, [5, 6, 7, 8], second):
        assert_same(r1, *reference(t, r0.learned, s, **kw))
        assert float(r1.learned["age"]) == 4.0


@pytest.mark.parametrize("learner", [DQNLearner(learning_starts=10, batch_size=8,
                                                hidden=(8,)),
                                     PPOLearner(n_steps=32, batch_size=16, n_epochs=2,
                                                hidden=(8,)),
                                     None], ids=["dqn", "ppo", "ea"])
def test_neural_and_ea_only_equal_the_per_individual_path(learner):
    env_id = "CartPole-v0"
    pset = pset_of(env_id)
    kw = dict(pset=pset, env_id=env_id, learner=learner, rewardless=0.3, infancy_episodes=2,
              eval_episodes=3)
    ts = trees(env_id, 4, 3)
    results = evaluate_population([Newborn(t) for t in ts], [11, 12, 13, 14], **kw)
    for t, s, res in zip(ts, [11, 12, 13, 14], results):
        # The stacked networks' matrix products round differently: weights agree to float
        # precision (and with these seeds no action flips, so the statistics agree exactly).
        assert_same(res, *reference(t, None, s, **kw),
                    exact_state=not isinstance(learner, (DQNLearner, PPOLearner)))
        assert res.stats["train_episodes"] == (2 if learner is not None else 1)


def test_results_do_not_depend_on_the_split():
    env_id = "CartPole-v0"
    pset = pset_of(env_id)
    fn = partial(evaluate_population, pset=pset, env_id=env_id, learner=QLearner(),
                 rewardless=0.3, infancy_episodes=3, eval_episodes=5)
    ts = trees(env_id, 6, 4)
    seeds = [derive_seed(9, 0, i) for i in range(6)]
    whole = fn([Newborn(t) for t in ts], seeds)
    parts = fn([Newborn(t) for t in ts[:2]], seeds[:2]) + fn([Newborn(t) for t in ts[2:5]],
                                                             seeds[2:5])
    parts += fn([Newborn(ts[5])], seeds[5:])
    with ProcessMap(2, "fork") as pmap:
        chunks = generation_batches([Newborn(t) for t in ts], seeds, 0, map_workers(pmap))
        assert [len(c[2]) for c in chunks] == [3, 3] and [c[1] for c in chunks] == [0, 3]
        pooled = [r for ch in pmap(partial(evaluate_chunk, fn), chunks) for r in ch]
    for a, b, c in zip(whole, parts, pooled):
        assert a.fitness == b.fitness == c.fitness and a.stats == b.stats == c.stats
        for k in a.learned:
            assert np.array_equal(a.learned[k], b.learned[k])
            assert np.array_equal(a.learned[k], c.learned[k])


def test_a_wide_tabular_cartpole_batch_equals_its_narrow_parts():
    """A batch of at least ``PLAIN_FLOAT_ROWS`` learning rows runs its infancies in the
    lockstep, narrower ones as plain-float loops: the same results either way."""
    env_id = "CartPole-v0"
    pset = pset_of(env_id)
    fn = partial(evaluate_population, pset=pset, env_id=env_id, learner=QLearner(),
                 rewardless=0.3, infancy_episodes=3, eval_episodes=5)
    n = PLAIN_FLOAT_ROWS + 2
    ts = [gp.PrimitiveTree.from_string(t, pset) for t in ("learn", "sequence(learn, a0)")] * 2
    ts += trees(env_id, n - len(ts), 5)
    seeds = [derive_seed(8, 0, i) for i in range(n)]
    whole = fn([Newborn(t) for t in ts], seeds)
    half = n // 2
    assert half < PLAIN_FLOAT_ROWS <= n
    parts = fn([Newborn(t) for t in ts[:half]], seeds[:half])
    parts += fn([Newborn(t) for t in ts[half:]], seeds[half:])
    for a, b in zip(whole, parts):
        assert a.fitness == b.fitness and a.stats == b.stats
        for k in a.learned:
            assert np.array_equal(a.learned[k], b.learned[k])


def assert_close(result, stats, state):
    """Statistics and weights agree to float rounding (stacked matrix products round
    differently from one network's)."""
    for k, v in stats.items():
        if isinstance(v, float) and np.isnan(v):
            assert np.isnan(result.stats[k]), k
        else:
            assert result.stats[k] == pytest.approx(v, rel=1e-9), k
    assert result.learned.keys() == state.keys()
    for k in state:
        np.testing.assert_allclose(result.learned[k], state[k], rtol=1e-4, atol=1e-5, err_msg=k)


PPO_TINY = dict(n_steps=24, batch_size=10, n_epochs=2, hidden=(8,))


@pytest.mark.parametrize("env_id, learner, rewardless", [
    ("CartPole-v0", PPOLearner(rewardless="skip", **PPO_TINY), 0.3),
    ("CartPole-v0", PPOLearner(rewardless="zero", entropy_schedule="age", anneal_steps=300,
                               **PPO_TINY), 0.5),
    ("Acrobot-v1", PPOLearner(rewardless="skip", entropy_schedule="age", **PPO_TINY), 0.3),
], ids=["cartpole-skip", "cartpole-zero-age-anneal", "acrobot-skip-age"])
def test_ppo_agrees_with_the_per_individual_path(env_id, learner, rewardless):
    """Fresh and inherited states: the batched infancy trains each member as its own
    PPOAgent (updates, chain breaks, finish), the maturity scores it alike."""
    pset = pset_of(env_id)
    acrobot = env_id == "Acrobot-v1"  # 500-step episodes: keep the per-step reference short
    kw = dict(pset=pset, env_id=env_id, learner=learner, rewardless=rewardless,
              infancy_episodes=1 if acrobot else 3, eval_episodes=3, mask_seed=1)
    ts = trees(env_id, 3 if acrobot else 5, 6)
    seeds = [21, 22, 23, 24, 25][:len(ts)]
    parent = reference(ts[0], None, 99, **kw)[1]
    learned = [None] * (len(ts) - 1) + [dict(parent, age=np.array(40.0))]
    results = evaluate_population([Newborn(t, s) for t, s in zip(ts, learned)], seeds, **kw)
    env = gym.make(env_id)
    trained = 0
    for t, state, s, res in zip(ts, learned, seeds, results):
        stats, want = reference(t, state, s, **kw)
        assert_close(res, stats, want)
        if state is None:
            state = learner.build(env.observation_space, env.action_space,
                                  seed=derive_seed(s, 1)).get_state()
        trained += not np.array_equal(res.learned["actor.0.weight"], state["actor.0.weight"])
    assert trained >= 2  # rollouts filled and the networks were updated


def test_ppo_same_seed_same_result_and_split_gives_the_whole():
    env_id = "CartPole-v0"
    pset = pset_of(env_id)
    fn = partial(evaluate_population, pset=pset, env_id=env_id,
                 learner=PPOLearner(**PPO_TINY), rewardless=0.3, infancy_episodes=3,
                 eval_episodes=4)
    ts = trees(env_id, 5, 7)
    seeds = [derive_seed(4, 0, i) for i in range(5)]
    whole = fn([Newborn(t) for t in ts], seeds)
    again = fn([Newborn(t) for t in ts], seeds)
    parts = fn([Newborn(t) for t in ts[:2]], seeds[:2]) + fn([Newborn(t) for t in ts[2:]],
                                                             seeds[2:])
    for a, b, c in zip(whole, again, parts):
        assert a.fitness == b.fitness == c.fitness and a.stats == b.stats == c.stats
        for k in a.learned:
            assert np.array_equal(a.learned[k], b.learned[k])
            assert np.array_equal(a.learned[k], c.learned[k])


def test_stats_keys_and_budgets():
    env_id = "CartPole-v0"
    pset = pset_of(env_id)
    ts = [gp.PrimitiveTree.from_string(t, pset) for t in ("a1", "learn")]
    res = evaluate_population([Newborn(t) for t in ts], [0, 1], pset=pset, env_id=env_id,
                              learner=QLearner(), infancy_episodes=4, eval_episodes=6)
    single = Newborn(ts[1])
    evaluate(single, pset=pset, env_id=env_id, learner=QLearner(), infancy_episodes=4,
             eval_episodes=6, seed=1)
    for r in res:
        assert r.stats.keys() == single.stats.keys()
        assert r.stats["train_episodes"] == 4 and r.stats["eval_episodes"] == 6
        assert float(r.learned["age"]) == 4.0
        assert r.stats["size"] == 1
    claim_all, learn = res
    assert claim_all.stats["instinct_ratio"] == 1.0 == claim_all.stats["train_instinct_ratio"]
    assert not claim_all.learned["visits"].any()
    assert learn.stats["instinct_ratio"] == 0.0 and learn.learned["visits"].sum() > 0


def test_deterministic_claiming_instinct_equals_evaluate_exactly():
    # A tree that claims every step draws nothing from the learner: the paths agree exactly.
    env_id = "Acrobot-v1"
    pset = pset_of(env_id)
    tree = gp.PrimitiveTree.from_string("selector(sequence(gt(x4, 0.0), a2), a0)", pset)
    kw = dict(pset=pset, env_id=env_id, learner=QLearner(), rewardless=0.3,
              infancy_episodes=1, eval_episodes=4)
    (res,) = evaluate_population([Newborn(tree)], [3], **kw)
    ind = Newborn(tree)
    assert evaluate(ind, seed=3, **kw) == res.fitness
    assert ind.stats == res.stats


def test_equals_evaluate_exactly():
    env_id = "CartPole-v0"
    pset = pset_of(env_id)
    kw = dict(pset=pset, env_id=env_id, learner=QLearner(), rewardless=0.3,
              infancy_episodes=3, eval_episodes=4)
    ts = trees(env_id, 4, 5)
    results = evaluate_population([Newborn(t) for t in ts], [1, 2, 3, 4], **kw)
    for t, s, res in zip(ts, [1, 2, 3, 4], results):
        ind = Newborn(t)
        assert evaluate(ind, seed=s, **kw) == res.fitness and ind.stats == res.stats


def test_env_ids_without_row_physics_run_on_gym_rows_as_evaluate_does():
    env_id = "CartPole-v0"
    gym.register("PlainCartPole-v9", entry_point="gymnasium.envs.classic_control:CartPoleEnv",
                 max_episode_steps=50)
    ranges = ((-2.4, 2.4), (-3.0, 3.0), (-0.2095, 0.2095), (-3.5, 3.5))
    pset = make_pset(gym.make("PlainCartPole-v9"), ranges=ranges)
    ts = [gp.PrimitiveTree.from_string(str(t), pset) for t in trees(env_id, 3, 6)]
    kw = dict(pset=pset, env_id="PlainCartPole-v9", learner=QLearner(), infancy_episodes=2,
              eval_episodes=3, ranges=ranges)
    res = evaluate_population([Newborn(gp.PrimitiveTree(t)) for t in ts], [1, 2, 3], **kw)
    for t, s, r in zip(ts, [1, 2, 3], res):
        ind = Newborn(t)
        assert evaluate(ind, seed=s, **kw) == r.fitness and ind.stats == r.stats


def failing_population(newborns, seeds):
    exc = ValueError("bad state")
    exc.member = 1
    raise exc


def failing_batch(newborns, seeds):
    raise RuntimeError("whole batch")


def short_batch(newborns, seeds):
    return []


def test_chunk_errors_name_generation_individual_and_tree():
    pset = pset_of("CartPole-v0")
    nbs = [Newborn(gp.PrimitiveTree.from_string(t, pset)) for t in ("a0", "learn")]
    with pytest.raises(EvaluationError, match=r"generation 4, individual 8 \(learn\): "
                                              r"ValueError: bad state"):
        evaluate_chunk(failing_population, (4, 7, nbs, [0, 1]))
    with pytest.raises(EvaluationError, match=r"generation 4, individuals 7\.\.8 .*whole batch"):
        evaluate_chunk(failing_batch, (4, 7, nbs, [0, 1]))
    with pytest.raises(EvaluationError, match="returned 0 results for 2 newborns"):
        evaluate_chunk(short_batch, (4, 7, nbs, [0, 1]))


def interrupted_in_compiled_code(newborns, seeds):
    """A user's evaluation whose own compiled code met Ctrl-C: the interrupt arrives as the
    cause of a ``SystemError``, as numba's dispatcher leaves it."""
    error = SystemError("CPUDispatcher(<function step>) returned a result with an exception set")
    error.__cause__ = KeyboardInterrupt()
    raise error


def test_an_interrupt_inside_an_evaluation_is_a_stop_not_a_failure():
    pset = pset_of("CartPole-v0")
    nbs = [Newborn(gp.PrimitiveTree.from_string("a0", pset))]
    with pytest.raises(KeyboardInterrupt):
        evaluate_chunk(interrupted_in_compiled_code, (4, 7, nbs, [0]))


def failing_evaluate(individual, seed=None):
    if str(individual) == "learn":
        raise ValueError(f"no learner for seed {seed}")
    individual.learned, individual.stats = {"w": np.ones(2)}, {"seed": seed}
    return (float(seed),)


def test_evaluate_each_is_a_batched_evaluation_of_a_per_individual_one():
    """What the loop uses for a toolbox without a batched evaluation: each newborn's fitness,
    learned state and statistics as evaluate left them; a failure names its individual."""
    pset = pset_of("CartPole-v0")
    nbs = [Newborn(gp.PrimitiveTree.from_string(t, pset)) for t in ("a0", "a1", "learn")]
    results = evaluate_each(failing_evaluate, nbs[:2], [5, 6])
    assert [r.fitness for r in results] == [(5.0,), (6.0,)]
    assert [r.stats for r in results] == [{"seed": 5}, {"seed": 6}]
    assert all(np.array_equal(r.learned["w"], np.ones(2)) for r in results)
    with pytest.raises(EvaluationError, match=r"generation 3, individual 12 \(learn\): "
                                              r"ValueError: no learner for seed 7"):
        evaluate_chunk(partial(evaluate_each, failing_evaluate), (3, 10, nbs, [5, 6, 7]))


def test_a_bad_inherited_state_names_its_member():
    pset = pset_of("CartPole-v0")
    nbs = [Newborn(gp.PrimitiveTree.from_string("learn", pset)) for _ in range(3)]
    nbs[2].learned = {"q": np.zeros((3, 2)), "visits": np.zeros((3, 2)), "age": 0.0}
    fn = partial(evaluate_population, pset=pset, env_id="CartPole-v0", learner=QLearner(),
                 infancy_episodes=1, eval_episodes=2)
    with pytest.raises(EvaluationError, match=r"individual 2 \(learn\): ValueError: .*shape"):
        evaluate_chunk(fn, (0, 0, nbs, [0, 1, 2]))


@pytest.mark.parametrize("kwargs, match", [
    (dict(infancy_episodes=-1), "infancy_episodes"),
    (dict(eval_episodes=0), "eval_episodes"),
    (dict(rewardless=2.0), "rewardless"),
    (dict(seeds=[1]), "seeds"),
])
def test_bad_input(kwargs, match):
    pset = pset_of("CartPole-v0")
    seeds = kwargs.pop("seeds", [1, 2])
    nbs = [Newborn(gp.PrimitiveTree.from_string("learn", pset)) for _ in range(2)]
    with pytest.raises(ValueError, match=match):
        evaluate_population(nbs, seeds, pset=pset, env_id="CartPole-v0", learner=QLearner(),
                            **kwargs)


def test_registered_partial_pickles_and_workers_of_maps():
    from evorl_deap.evolution.toolbox import make_toolbox

    tb = make_toolbox("CartPole-v0", "q", seed=1, population_size=4)
    back = pickle.loads(pickle.dumps(tb.evaluate_population))
    assert back.keywords.keys() == tb.evaluate_population.keywords.keys()
    assert {k: v for k, v in back.keywords.items() if k != "pset"} == \
        {k: v for k, v in tb.evaluate_population.keywords.items() if k != "pset"}
    assert map_workers(tb.map) == 1
    assert not hasattr(make_toolbox("CartPole-v0", "q", batched=False), "evaluate_population")
    with pytest.raises(TypeError, match="batched"):
        make_toolbox("CartPole-v0", "q", batched="yes")
    assert [len(c[2]) for c in generation_batches(list(range(5)), list(range(5)), 0, 2)] == [2, 3]
    assert [len(c[2]) for c in generation_batches(list(range(2)), list(range(2)), 0, 8)] == [1, 1]


@dataclass(frozen=True)
class OwnLearner:
    """A user's own learner config: not one of ours, so it runs as live learners."""

    q: QLearner = QLearner(epsilon=0.3)

    def build(self, observation_space, action_space, *, seed=None, binning=None, env_id=None):
        return self.q.build(observation_space, action_space, seed=seed, binning=binning,
                            env_id=env_id)


@pytest.mark.parametrize("env_id, env_kwargs", [("CartPole-v0", None),
                                                ("FrozenLake-v1", {"is_slippery": True})])
def test_a_custom_learner_lives_through_the_loop_as_the_scalar_runner_trains_it(env_id,
                                                                                  env_kwargs):
    pset = make_pset(gym.make(env_id))
    learner = OwnLearner()
    kw = dict(pset=pset, env_id=env_id, learner=learner, rewardless=0.3, infancy_episodes=3,
              eval_episodes=4, mask_seed=1)
    ts = trees(env_id, 4, 8) if env_id == "CartPole-v0" else [
        gp.PrimitiveTree.from_string(t, pset) for t in ("learn", "selector(le(x0, 6.0), learn)")]
    seeds = [31 + i for i in range(len(ts))]
    results = evaluate_population([Newborn(t) for t in ts], seeds, env_kwargs=env_kwargs, **kw)
    stacked = evaluate_population([Newborn(t) for t in ts], seeds, env_kwargs=env_kwargs,
                                  **dict(kw, learner=learner.q))
    for t, s, res, twin in zip(ts, seeds, results, stacked):
        if env_kwargs is None:
            assert_same(res, *reference(t, None, s, **kw))
        assert res.fitness == twin.fitness and res.stats == twin.stats  # = StackedQ's
        for k in twin.learned:
            assert np.array_equal(res.learned[k], twin.learned[k])


@pytest.mark.parametrize("env_id, kwargs", [("CartPole-v0", {}), ("Acrobot-v1", {}),
                                            ("FrozenLake-v1", {"is_slippery": True})])
def test_the_public_maturity_equals_a_vector_env_rollout(env_id, kwargs):
    """``maturity`` of a live learner (what rl_only and re-scoring call) on the loop's rows
    against ``make_vec_env``."""
    pset = pset_of(env_id) if not kwargs else make_pset(gym.make(env_id))
    env = make_env(env_id, **kwargs)
    live = QLearner().build(env.observation_space, env.action_space, seed=4,
                            binning=env.binning, env_id=env_id)
    train(env, live, 3, seed=5)
    for text in ("learn", str(trees(env_id, 3, 2)[0]) if not kwargs else "a1"):
        inst = compile_bt(gp.PrimitiveTree.from_string(text, pset), pset)
        for learner in (live, None):
            got = maturity(inst, learner, env_id, 6, 17, 1, **kwargs)
            want = vector_maturity(inst, learner, env_id, 6, 17, 1, **kwargs)
            assert np.array_equal(got[0], want[0]) and got[1:] == want[1:]
