"""The lockstep infancy (evorl_deap/evolution/lockstep.py): its faces for RL-only training.

Blocks of episodes on continued generators, per-member episode counts, a mask per member,
``finish`` as an option, and the silent-everywhere lockstep (no ticker) against the ticked
one. Each member's result is compared with the same member trained some other way: in one
block, alone, or on the plain-float CartPole path.
"""

import numpy as np
import pytest
from deap import gp

from evorl_deap.bt import PopulationInstinct, compile_bt, make_pset
from evorl_deap.envs import env_spec, make_env, row_physics
from evorl_deap.evolution.greedy import TableGreedy
from evorl_deap.evolution.lockstep import InfancyStats, World, infancy_loop, maturity_loop
from evorl_deap.learners import QLearner, StackedQ

ENV = "CartPole-v0"
SHARES = (0.0, 0.3, 0.5)
CLAIMS_SOME = "selector(sequence(gt(x2, 0.0), a1), learn)"


def cells_of(obs, env_cells):
    return env_cells  # the tables use the env's cells (QLearner's default)


def setup(n, trees=("learn",), shares=SHARES):
    """``(world, pinst, stacked, rngs)``: ``n`` members, member ``i`` ticked by
    ``trees[i % len(trees)]`` on the rewardless mask of ``shares[i % len(shares)]``."""
    envs = [make_env(ENV, shares[i % len(shares)], mask_seed=i) for i in range(n)]
    env = envs[0]
    pset = make_pset(env, env_id=ENV)
    instincts = [compile_bt(gp.PrimitiveTree.from_string(trees[i % len(trees)], pset), pset)
                 for i in range(n)]
    masks = np.stack([e.mask for e in envs])
    stacked = StackedQ.build(QLearner(), env.observation_space, env.action_space, [None] * n,
                             [100 + i for i in range(n)], binning=env.binning, env_id=ENV)
    assert stacked.binning == env.binning
    world = World(row_physics(ENV), int(env_spec(ENV).max_episode_steps), env.binning, masks)
    return world, PopulationInstinct(instincts), stacked, rngs_of(n)


def rngs_of(n):
    return [np.random.default_rng(7 + i) for i in range(n)]


def member_state(stacked, m):
    return {k: v.copy() for k, v in stacked.state(m).items()}


def assert_same_state(a, b):
    assert set(a) == set(b)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


@pytest.mark.parametrize("blocks", [[[5, 4, 6]], [[2, 3, 1], [3, 1, 5]], [[1, 0, 6], [4, 4, 0]]])
def test_blocks_on_continued_generators_equal_one_block(blocks):
    """RL-only's blocks: any split of each member's episodes gives the same tables, counts
    and steps as all of them in one call."""
    world, pinst, stacked, rngs = setup(3)
    steps = np.zeros(3, dtype=np.int64)
    for counts in blocks:
        stats = InfancyStats(3)
        infancy_loop(world, pinst, stacked, cells_of, rngs, np.array(counts), stats,
                     finish=False)
        steps += stats.steps
    world, pinst, whole, rngs = setup(3)
    stats = InfancyStats(3)
    infancy_loop(world, pinst, whole, cells_of, rngs, np.sum(blocks, axis=0), stats,
                 finish=False)
    np.testing.assert_array_equal(steps, stats.steps)
    for m in range(3):
        assert_same_state(member_state(stacked, m), member_state(whole, m))



@pytest.mark.parametrize("trees", [("learn",), ("learn", CLAIMS_SOME)])
def test_on_episodes_hears_every_episode_end_and_can_stop_a_member_there(trees):
    """``on_episodes(members)`` after each step's episode ends, each member's end of an
    episode once; a member it stops has played just those episodes, and its learner is that
    of a member asked for that many (the others do not notice)."""
    heard = np.zeros(3, dtype=np.int64)

    def stop_member_1_after_2(members):
        heard[members] += 1
        return (members == 1) & (heard[members] == 2)

    world, pinst, stacked, rngs = setup(3, trees)
    stats = InfancyStats(3)
    infancy_loop(world, pinst, stacked, cells_of, rngs, np.array([4, 5, 3]), stats,
                 finish=False, on_episodes=stop_member_1_after_2)
    assert heard.tolist() == [4, 2, 3] and [len(r) for r in stats.returns] == [4, 2, 3]
    world, pinst, asked, rngs = setup(3, trees)
    want = InfancyStats(3)
    infancy_loop(world, pinst, asked, cells_of, rngs, np.array([4, 2, 3]), want, finish=False)
    assert stats.returns == want.returns
    for m in range(3):
        assert_same_state(member_state(stacked, m), member_state(asked, m))



@pytest.mark.parametrize("trees", [("learn",), ("learn", CLAIMS_SOME)])
def test_a_member_with_its_own_mask_row_trains_as_it_would_alone(trees):
    """A mask per member (``World.mask`` of shape (members, cells)), with and without the
    ticker (a member that claims some states makes the lockstep tick every row)."""
    world, pinst, stacked, rngs = setup(4, trees)
    stats = InfancyStats(4)
    infancy_loop(world, pinst, stacked, cells_of, rngs, 6, stats, finish=False)
    for m in range(0, 4, len(trees)):  # the silent members
        # one mask row for all members (the life loop's form)
        alone_world = World(world.rows, world.max_steps, world.binning, world.mask[m])
        alone = StackedQ.build(QLearner(), *spaces(), [None], [100 + m],
                               binning=world.binning, env_id=ENV)
        alone_stats = InfancyStats(1)
        infancy_loop(alone_world, PopulationInstinct([pinst.instincts[m]]), alone, cells_of,
                     [rngs_of(4)[m]], 6, alone_stats, finish=False)
        assert_same_state(member_state(stacked, m), member_state(alone, 0))
        assert stats.returns[m] == alone_stats.returns[0]
        assert stats.steps[m] == alone_stats.steps[0] and stats.instinct_steps[m] == 0


def spaces():
    env = make_env(ENV, 0.0)
    return env.observation_space, env.action_space


def test_the_plain_float_path_equals_the_lockstep_with_a_mask_per_member():
    """``finish=True`` sends tabular CartPole to the plain-float loops, ``finish=False``
    keeps the numpy lockstep: the same tables, returns and steps."""
    results = []
    for finish in (True, False):
        world, pinst, stacked, rngs = setup(3)
        stats = InfancyStats(3)
        infancy_loop(world, pinst, stacked, cells_of, rngs, np.array([4, 7, 5]), stats,
                     finish=finish)
        results.append((stacked, stats))
    (a, sa), (b, sb) = results
    for m in range(3):
        assert_same_state(member_state(a, m), member_state(b, m))
        assert sa.returns[m] == sb.returns[m] and len(sa.returns[m]) == [4, 7, 5][m]
    np.testing.assert_array_equal(sa.steps, sb.steps)


class Spy:
    """A stacked learner that records ``end_episode`` and ``finish`` calls per member."""

    def __init__(self, stacked) -> None:
        self.stacked = stacked
        self.gamma = stacked.gamma
        self.calls = []

    def act(self, members, cells, explore=True):
        return self.stacked.act(members, cells, explore)

    def observe(self, *args) -> None:
        self.stacked.observe(*args)

    def end_episode(self, members) -> None:
        self.calls += [("end", m) for m in np.asarray(members).tolist()]

    def finish(self, members) -> None:
        self.calls += [("finish", m) for m in np.asarray(members).tolist()]


@pytest.mark.parametrize("finish", [True, False])
def test_finish_follows_each_members_last_episode_or_never(finish):
    counts = np.array([3, 0, 2])
    world, pinst, stacked, rngs = setup(3)
    spy = Spy(stacked)
    stats = InfancyStats(3)
    infancy_loop(world, pinst, spy, cells_of, rngs, counts, stats, finish=finish)
    for m, n in enumerate(counts.tolist()):
        mine = [kind for kind, who in spy.calls if who == m]
        assert mine == ["end"] * n + (["finish"] if finish else [])
        assert len(stats.returns[m]) == n
    assert stats.steps[1] == 0 and stats.returns[1] == []


def test_a_negative_episode_count_is_refused_naming_the_argument():
    world, pinst, stacked, rngs = setup(3)
    with pytest.raises(ValueError, match=r"episodes must be >= 0 for every member; got "):
        infancy_loop(world, pinst, stacked, cells_of, rngs, np.array([2, -1, 2]),
                     InfancyStats(3))


def test_table_greedy_of_some_members_equals_theirs_in_the_whole_table():
    """``TableGreedy(stacked, members)`` takes the argmax of those tables only, each called by
    its position: the same actions as the whole table's for those members."""
    obs_space, act_space = spaces()
    stacked = StackedQ.build(QLearner(), obs_space, act_space, [None] * 5, list(range(5)),
                             env_id=ENV)
    stacked.q[...] = np.random.default_rng(0).normal(size=stacked.q.shape)
    members = np.array([3, 0, 4])
    obs = np.random.default_rng(1).uniform(-0.2, 0.2, size=(40, 4))
    rows = np.repeat(np.arange(3), [10, 20, 10])
    np.testing.assert_array_equal(TableGreedy(stacked, members)(rows, obs),
                                  TableGreedy(stacked)(members[rows], obs))


def test_a_maturity_of_silent_trees_skips_the_ticks_and_changes_nothing():
    """Rows whose trees claim no state are acted by the learner without ticking them; forced
    through the ticks (``silent`` cleared), the same returns and steps."""
    world, pinst, stacked, _ = setup(4, trees=("learn",))
    stacked.q[...] = np.random.default_rng(3).normal(size=stacked.q.shape)
    assert pinst.ticker(np.arange(4), 4).silent
    skipped = maturity_loop(world, pinst, TableGreedy(stacked), [5, 6, 7, 8], 6)
    pinst.silent[:] = False
    assert not pinst.ticker(np.arange(4), 4).silent
    ticked = maturity_loop(world, pinst, TableGreedy(stacked), [5, 6, 7, 8], 6)
    for a, b in zip(skipped, ticked):
        np.testing.assert_array_equal(a, b)
    _, claiming, _, _ = setup(2, trees=("learn", CLAIMS_SOME))
    assert not claiming.ticker(np.arange(2), 4).silent
