"""RL-only runs in lockstep: many trials and rewardless shares of one env and learner at once.

:func:`~evorl_deap.evolution.baselines.rl_only` trains one learner on one environment. The
paper's grid runs it 10 trials x every rewardless share per env and learner, and each run
steps one environment at a time. :func:`rl_only_lockstep` runs such a group as one stacked
learner (a member per run) on the env's row physics (a row per run), and scores the members
that reach an evaluation point together in one batched maturity (``members x eval_episodes``
rows). It is
also how one RL-only run trains: ``rl_only`` is a lockstep of one. Envs without row physics
(or with ``gym.make`` keywords) run on :class:`~evorl_deap.envs.GymRows`, and a learner config
without a stacked form behind :class:`~evorl_deap.evolution.life.LiveLearners`, as in the
life loop.

The one idea: each run keeps its own random streams, the ones ``rl_only`` uses with the same
seed: its environment stream (the row's generator, seeded as ``rl_only``'s first reset and
continued from episode to episode), its learner's exploration draws (the stacked member
seeded as ``rl_only``'s learner), its rewardless mask (``mask_seed`` = the run's seed) and its
evaluation seeds. So a run's logbook and learned state do not depend on the other members:
for tabular Q they are *identical* to ``rl_only``'s, for DQN and PPO equal to float rounding
(the stacked networks compute the same arithmetic in other groupings).

Training is the life loop's infancy (:func:`~evorl_deap.evolution.lockstep.infancy_loop`)
with the tree ``learn`` for every member: silent everywhere, so every step is the learner's
and each transition spans one env step (the state where the learner acted, its action, the
reward, 0 in a rewardless state and then without feedback, the next state and ``gamma``). The
loop runs on the members' own masks (one row of ``World.mask`` per member) and generators
(continued from span to span), without ``finish``, which each member's learner gets once, at
the end of its budget. A member is evaluated as soon as it has played its ``eval_every``
episodes (the members that reach a point in the same step together), and trains on while
the others finish theirs: members play episodes of very different lengths (a CartPole
learner that balances plays 200 steps, one that does not 10 to 30), and a lockstep that
waited for the slowest member at every point would spend most of its steps on a few rows.
It waits only where the group is checkpointed (every ``checkpoint_every`` points), so that a
checkpoint holds no episode in flight.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from deap import tools

from evorl_deap.bt import PopulationInstinct, compile_bt, make_pset, parse_bt
from evorl_deap.envs import env_rows, env_spec, gym_kwargs_for, make_env
from evorl_deap.evolution.checkpoint import fingerprint, load_checkpoint, save_checkpoint
from evorl_deap.evolution.life import _count, _state_key, greedy_of, stack_learners
from evorl_deap.evolution.lockstep import InfancyStats, World, infancy_loop, maturity_loop
from evorl_deap.evolution.seeding import derive_seed
from evorl_deap.evolution.toolbox import resolve_learner

__all__ = ["rl_only_lockstep"]

LOGBOOK_HEADER = ["gen", "nevals", "episodes", "steps", "eval_steps", "fitness", "instinct",
                  "size"]


def _check(runs, budget, eval_every, checkpoint_every) -> list[tuple[float, int]]:
    for name, value in (("budget", budget), ("eval_every", eval_every),
                        ("checkpoint_every", checkpoint_every)):
        _count(name, value, 1)
    out = []
    for run in runs:
        try:
            share, seed = run
        except (TypeError, ValueError):
            raise ValueError(f"runs must be (rewardless, seed) pairs; got {run!r}") from None
        if not 0.0 <= share <= 1.0:
            raise ValueError(f"rewardless must be in [0, 1]; got {share!r} in {run!r}")
        if isinstance(seed, bool) or int(seed) != seed:
            raise ValueError(f"seed must be an integer; got {seed!r} in {run!r}")
        out.append((float(share), int(seed)))
    if not out:
        raise ValueError("runs must hold at least one (rewardless, seed) pair")
    if len(set(out)) != len(out):
        raise ValueError(f"runs must be distinct; got {runs!r}")
    return out


class _Group:
    """The live state of a group: stacked learner, row streams, masks, logbooks, counters."""

    def __init__(self, env_id, config, runs, bins, ranges, env_kwargs) -> None:
        envs = [make_env(env_id, share, seed=derive_seed(seed, 0), mask_seed=seed, bins=bins,
                         ranges=ranges, **env_kwargs) for share, seed in runs]
        try:
            first = envs[0]
            self.binning = first.binning
            self.masks = np.stack([np.asarray(e.mask, dtype=bool) for e in envs])
            self.stacked = stack_learners(
                config, first.observation_space, first.action_space, first.binning,
                [None] * len(runs), [derive_seed(seed, 1) for _, seed in runs],
                [derive_seed(seed, 0) for _, seed in runs], env_id)
        finally:
            for e in envs:
                e.close()
        self.rngs = [np.random.default_rng(derive_seed(seed, 2)) for _, seed in runs]
        self.logbooks = []
        for _ in runs:
            logbook = tools.Logbook()
            logbook.header = list(LOGBOOK_HEADER)
            self.logbooks.append(logbook)
        n = len(runs)
        self.episodes = np.zeros(n, dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.eval_steps = np.zeros(n, dtype=np.int64)
        self.point = 0
        self.active = np.ones(n, dtype=bool)


class _Span:
    """One span of training: every active member's next episodes in one lockstep, each member
    evaluated (``on_episodes`` of the infancy loop) as soon as it has played an evaluation
    point's episodes, while the others train on; a member that reaches ``threshold`` stops
    there. Its ``k``-th evaluation in the span is point ``group.point + k``, as if every
    member had waited for the others at each point."""

    def __init__(self, group: _Group, world: World, pinst, runs, eval_every: int,
                 eval_episodes: int, budget: int, threshold, on_eval, points: int | None
                 ) -> None:
        self.group, self.world, self.pinst, self.runs = group, world, pinst, runs
        self.eval_every, self.eval_episodes, self.budget = eval_every, eval_episodes, budget
        self.threshold, self.on_eval, self.span_points = threshold, on_eval, points
        n = len(runs)
        self.stats = InfancyStats(n)
        self.played = np.zeros(n, dtype=np.int64)
        self.points = np.zeros(n, dtype=np.int64)
        #: ``(point, member)`` of the evaluations whose ``on_eval`` waits for the checkpoint.
        self.deferred: list[tuple[int, int]] = []

    def train(self, counts: np.ndarray) -> None:
        """``counts[i]`` training episodes of member ``i`` (fewer if it stops), each member's
        stream and learner continued, ``finish`` left to the end of the budget."""
        group = self.group
        infancy_loop(self.world, self.pinst, group.stacked,
                     _state_key(group.stacked, group.binning), group.rngs, counts, self.stats,
                     finish=False, on_episodes=self)
        group.steps += self.stats.steps
        group.episodes += self.played
        group.point += int(self.points.max())

    def __call__(self, members: np.ndarray) -> np.ndarray:
        group = self.group
        self.played[members] += 1
        episodes = group.episodes[members] + self.played[members]
        stop = episodes >= self.budget
        at = (episodes % self.eval_every == 0) | stop
        if not at.any():
            return stop
        due = members[at]
        if stop.any():
            group.stacked.finish(members[stop])  # the end of training: PPO trains on the rest
        points = group.point + self.points[due]
        self.points[due] += 1
        _evaluate(group, self.world, self.pinst, self.runs, due, points, episodes[at],
                  group.steps[due] + self.stats.steps[due], self.eval_episodes)
        if self.threshold is not None:
            best = np.array([group.logbooks[m].chapters["fitness"][-1]["max"]
                             for m in due.tolist()])
            stop[at] |= best >= self.threshold
        group.active[members[stop]] = False
        # A member's last evaluation of a checkpointed span is reported after the checkpoint.
        last = stop[at] | (self.points[due] == self.span_points)
        for m, point, wait in zip(due.tolist(), points.tolist(), last.tolist()):
            if wait and self.span_points is not None:
                self.deferred.append((point, m))
            elif self.on_eval is not None:
                self.on_eval(m, point, group.logbooks[m])
        return stop


def _evaluate(group: _Group, world: World, pinst, runs, members: np.ndarray, points,
              episodes, steps, eval_episodes: int) -> None:
    """Every member in ``members`` greedily on the true reward at its evaluation point,
    having trained ``episodes`` episodes of ``steps`` env steps; one logbook row each.
    Maturity row group ``i`` is member ``members[i]`` (a table of every member can be large,
    and few members are due at once: the greedy policy is of these members only)."""
    greedy = greedy_of(group.stacked, 0, members)

    seeds = [derive_seed(runs[m][1], 3, p) for m, p in zip(members.tolist(), points.tolist())]
    returns, eval_steps, _ = maturity_loop(world, pinst, greedy, seeds, eval_episodes)
    for i, m in enumerate(members.tolist()):
        group.eval_steps[m] += int(eval_steps[i])
        mean = float(returns[i].mean())
        group.logbooks[m].record(
            gen=int(points[i]), nevals=1, episodes=int(episodes[i]),
            steps=int(steps[i]), eval_steps=int(group.eval_steps[m]),
            fitness={"avg": mean, "std": 0.0, "min": mean, "max": mean},
            instinct={"avg": 0.0, "min": 0.0, "max": 0.0},
            size={"avg": 0.0, "max": 0.0},
        )


def _world(env_id: str, group: _Group, bins, ranges, env_kwargs: dict) -> World:
    """The env's rows (see :func:`~evorl_deap.envs.env_rows`). Rewards come back
    true; the members' own masks take them away."""
    rows, max_steps, check = env_rows(env_id, env_kwargs, rewardless=0.0, bins=bins,
                                      ranges=ranges)
    return World(rows, max_steps, group.binning, group.masks, check)


def _silent_instincts(env_id: str, env_kwargs: dict, n: int) -> PopulationInstinct:
    """``n`` members whose tree is ``learn``: silent everywhere, so the learner decides every
    step."""
    env = make_env(env_id, 0.0, **env_kwargs)
    try:
        pset = make_pset(env, env_id=env_id)
    finally:
        env.close()
    return PopulationInstinct([compile_bt(parse_bt("learn", pset), pset)] * n)


def rl_only_lockstep(
    env_id: str,
    learner="q",
    runs: Sequence[tuple[float, int]] = ((0.0, 0),),
    budget: int = 60_000,
    *,
    eval_every: int = 10,
    eval_episodes: int = 100,
    exploration: str | None = None,
    bins=None,
    ranges=None,
    env_kwargs: dict | None = None,
    learner_kwargs: dict | None = None,
    stop_when_solved: bool = False,
    checkpoint=None,
    checkpoint_every: int = 1,
    resume: bool = False,
    trust_checkpoint: bool = False,
    on_eval: Callable | None = None,
    on_finish: Callable | None = None,
) -> list[tuple[dict, tools.Logbook]]:
    """Train one learner per ``(rewardless, seed)`` of ``runs`` for ``budget`` episodes, all at
    once; each as :func:`~evorl_deap.evolution.baselines.rl_only` with the same arguments
    trains it (see the module docstring).

    :param runs: ``(rewardless share, seed)`` pairs, distinct.
    :param eval_every: training episodes between greedy evaluations on the true reward
        (default 10, so that ``@N`` resolves to 10 episodes, as in the paper's RL-only
        cells); the learned state is the same for any value.
    :param env_kwargs: keyword arguments for ``gym.make`` (see :func:`~evorl_deap.make_env`;
        the run then steps gymnasium instances, not row physics).
    :param learner_kwargs: fields of the learner config (see
        :func:`~evorl_deap.evolution.toolbox.resolve_learner`).
    :param checkpoint: one file for the whole group, written atomically after every
        ``checkpoint_every``-th evaluation point and at the end (``None``: none); an
        interrupted run resumes from the last one written.
    :param resume: continue from ``checkpoint`` if it exists (same settings required; a
        checkpoint of other settings raises :class:`~evorl_deap.evolution.CheckpointError`, as
        does one not signed with this user's key).
    :param trust_checkpoint: resume from a checkpoint signed with another key.
    :param on_eval: called as ``on_eval(index, point, logbook)`` for each member evaluated,
        as it is evaluated, or after the checkpoint where the point has one (an exception
        there stops the run, which can then resume).
    :param on_finish: called as ``on_finish(index, learned_state, logbook)`` once per member
        as it stops (its budget trained, or solved), after the checkpoint that holds the stop
        where there is one, so a caller can keep a finished run while the others train on; a
        resumed group calls it first for every member its checkpoint holds stopped (the same
        state and logbook again, if the caller kept them before).
    :returns: one ``(learned_state, logbook)`` per run, in order.
    :raises ValueError: for bad arguments, naming the argument.
    """
    runs = _check(runs, budget, eval_every, checkpoint_every)
    config = resolve_learner(learner, exploration, learner_kwargs)
    if config is None:
        raise ValueError("rl_only needs a learner; got None (use ea_only for EA-only)")
    if resume and checkpoint is None:
        raise ValueError("resume=True needs a checkpoint path")
    for name, hook in (("on_eval", on_eval), ("on_finish", on_finish)):
        if hook is not None and not callable(hook):
            raise TypeError(f"{name} must be callable; got {hook!r}")
    env_kwargs = gym_kwargs_for(env_id, env_kwargs)
    digest = fingerprint(("rl_only", env_id, config, int(budget), tuple(runs), int(eval_every),
                          int(eval_episodes), bins, ranges, stop_when_solved,
                          sorted(env_kwargs.items())))
    if resume and Path(checkpoint).exists():
        group = load_checkpoint(checkpoint, digest, trust=trust_checkpoint)["group"]
    else:
        group = _Group(env_id, config, runs, bins, ranges, env_kwargs)
    world = _world(env_id, group, bins, ranges, env_kwargs)
    try:
        _report_finished(group, ~group.active, on_finish)
        _train_and_evaluate(group, world, runs, budget, eval_every, eval_episodes,
                            _silent_instincts(env_id, env_kwargs, len(runs)),
                            env_spec(env_id).reward_threshold if stop_when_solved else None,
                            (checkpoint, checkpoint_every, digest), (on_eval, on_finish))
    finally:
        if hasattr(world.rows, "close"):
            world.rows.close()
    return [(group.stacked.state(m), group.logbooks[m]) for m in range(len(runs))]


def _report_finished(group: _Group, members: np.ndarray, on_finish) -> None:
    """``on_finish`` for each member flagged in ``members``, with its state and logbook."""
    if on_finish is not None:
        for m in np.flatnonzero(members).tolist():
            on_finish(m, group.stacked.state(m), group.logbooks[m])


def _train_and_evaluate(group: _Group, world: World, runs, budget: int, eval_every: int,
                        eval_episodes: int, pinst, threshold, saving, hooks) -> None:
    """Spans of training (:class:`_Span`), each member evaluated after every ``eval_every``
    training episodes, until each has trained ``budget`` episodes (or reached ``threshold``).
    With a checkpoint, a span is ``checkpoint_every`` evaluation points, after which the group
    waits for its slowest member and is saved; without one, the whole budget is one span."""
    checkpoint, checkpoint_every, digest = saving
    on_eval, on_finish = hooks
    points = checkpoint_every if checkpoint is not None else None
    while group.active.any():
        active = group.active.copy()
        span = _Span(group, world, pinst, runs, eval_every, eval_episodes, budget, threshold,
                     on_eval, points)
        episodes = budget - group.episodes if points is None else np.minimum(
            points * eval_every, budget - group.episodes)
        span.train(np.where(group.active, episodes, 0))
        if checkpoint is not None:
            save_checkpoint(checkpoint, {"group": group}, digest)
        if on_eval is not None:
            for point, m in sorted(span.deferred):
                on_eval(m, point, group.logbooks[m])
        _report_finished(group, active & ~group.active, on_finish)
