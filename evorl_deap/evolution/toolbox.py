"""``make_toolbox``: a ready Evo-RL composition, with the paper's preset and ours.

A DEAP user composes a ``base.Toolbox`` by hand; this module does the same with our pieces for
users who would rather not. ``preset="paper"`` is the paper's evolutionary settings (its
Section 5) exactly plus our RL settings: the paper gives no RL hyperparameter at all (no
epsilon, learning rate, network, replay or target setting), so the learner configs'
documented defaults are ours, as is the constant exploration schedule. It is the default.
``preset="lineage"`` adds two changes of ours, each one also switchable on its own:

* ``exploration="age"`` (ours): the learner's exploration decays with its lineage's age, the
  number of infancy episodes its ancestors trained, instead of a constant epsilon;
* ``merge="visits"`` (ours, tabular Q only): the mate's Q-table merge weights each parent's
  entry by its visit count instead of the paper's plain mean.

At the paper's full budget (CartPole-v0, eQ-learning, 10 trials at each of six rewardless
shares) the two presets measured level, so the paper's is the default; the numbers are on
the results page of the documentation.
"""

from __future__ import annotations

import dataclasses
import random
from dataclasses import dataclass, field
from typing import Any

from deap import base, gp, tools

from evorl_deap.bt import DEFAULT_NODES, gen_bt, make_pset
from evorl_deap.envs import gym_kwargs_for, make_binning, make_env
from evorl_deap.envs.rewardless import check_fraction
from evorl_deap.evolution.dispatch import EvaluationPair
from evorl_deap.evolution.evaluate import evaluate, evaluate_population
from evorl_deap.evolution.loop import ea_evorl, same_agent
from evorl_deap.evolution.operators import mate, mut_learned, mutate
from evorl_deap.evolution.parallel import make_map
from evorl_deap.learners import DQNLearner, PPOLearner, QLearner

__all__ = [
    "PRESETS", "RENAMED_PRESETS", "EvoRLFitness", "EvoRLIndividual", "Preset", "Settings",
    "check_preset", "evolve", "make_toolbox", "resolve_learner",
]

LEARNERS = {"q": QLearner, "dqn": DQNLearner, "ppo": PPOLearner}


@dataclass(frozen=True)
class Preset:
    """The settings a preset fixes: the paper's Section 5 values unless marked ours.

    Every evolutionary setting the paper states is here with its value; the paper states no RL
    setting, so ``exploration`` and the learner configs' defaults are ours.
    """

    #: Crossover probability per pair.
    cxpb: float = 0.5
    #: Tree mutation probability per individual.
    mutpb: float = 0.15
    #: Learned-state mutation probability per individual, independent of the tree's.
    learned_mutpb: float = 0.2
    #: Probability that each element of a mutated learned state changes.
    learned_indpb: float = 0.1
    #: Tournament size of the selection.
    tournsize: int = 3
    #: Individuals per generation.
    population_size: int = 30
    #: Generations after generation 0 (200 x 30 x 10 = 60,000 training episodes).
    ngen: int = 199
    #: Training episodes per individual and generation.
    infancy_episodes: int = 10
    #: Greedy evaluation episodes that make the fitness.
    eval_episodes: int = 100
    #: The learner's exploration schedule, ours either way (the paper states none):
    #: ``"constant"`` (the learner config's fixed ``epsilon``) or ``"age"`` (decaying with the
    #: lineage's age).
    exploration: str = "constant"
    #: ``"mean"`` (the paper) or ``"visits"`` (ours, Q-tables only): how the mate merges.
    merge: str = "mean"
    #: Depth range of the initial trees (half-and-half generation).
    init_depth: tuple[int, int] = (1, 3)
    #: Height limit of varied trees (the paper gives none; ours, against bloat).
    max_height: int = 8
    #: Node limit of varied trees (the paper gives none; ours: an instinct stays readable and
    #: cheap to tick; without it EA-only trees grew past 350 nodes in 500 generations).
    max_size: int = 48


#: ``"paper"`` (the default): the paper's evolutionary settings exactly plus our RL settings
#: (constant exploration, the learner configs' defaults); ``"lineage"``: ``"paper"`` with
#: exploration by lineage age and, for tabular Q, the visit-weighted merge.
PRESETS: dict[str, Preset] = {
    "paper": Preset(),
    "lineage": Preset(exploration="age", merge="visits"),
}

#: Presets by their former names (``"lineage"`` was ``"default"`` until the paper's preset
#: became the default); run folders that use an old name are read with the new one.
RENAMED_PRESETS = {"default": "lineage"}


def check_preset(preset: str) -> str:
    """``preset`` if it names a preset.

    :raises ValueError: naming the presets, and the new name of a renamed one.
    """
    if preset not in PRESETS:
        hint = (f" (the preset {preset!r} is now called {RENAMED_PRESETS[preset]!r})"
                if preset in RENAMED_PRESETS else "")
        raise ValueError(f"preset must be one of {', '.join(PRESETS)}; got {preset!r}{hint}")
    return preset


@dataclass(frozen=True)
class Settings:
    """Everything ``make_toolbox`` resolved; ``evolve`` and reports read it."""

    env_id: str
    method: str
    learner: Any
    rewardless: float
    seed: int | None
    preset: str
    params: Preset
    workers: int | None = 1
    ray_address: str | None = None
    #: Keyword arguments for ``gym.make`` (env constructor arguments, ``max_episode_steps``).
    env_kwargs: dict = field(default_factory=dict)


def _tuples(value):
    """JSON lists (from the CLI or a run folder) as the tuples the learner configs hold."""
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    return value


def resolve_learner(learner, exploration: str | None = None,
                    learner_kwargs: dict | None = None):
    """A learner config from ``"q" | "dqn" | "ppo" | None`` or a config object, with the
    exploration schedule set where the config has one, then ``learner_kwargs`` (config
    fields, e.g. ``{"bins": 4}`` or ``{"obs_encoding": "one_hot"}``; lists become tuples).

    :raises TypeError: naming any ``learner_kwargs`` key that is not a field of the config.
    """
    if learner is None:
        if learner_kwargs:
            raise ValueError(f"learner_kwargs {sorted(learner_kwargs)} need a learner; got "
                             f"learner=None (EA-only)")
        return None
    if isinstance(learner, str):
        if learner not in LEARNERS:
            raise ValueError(f"learner must be one of {sorted(LEARNERS)} or None; got {learner!r}")
        learner = LEARNERS[learner]()
    if exploration is not None and hasattr(learner, "epsilon_schedule"):
        learner = dataclasses.replace(learner, epsilon_schedule=exploration)
    if learner_kwargs:
        if not isinstance(learner_kwargs, dict):
            raise TypeError(f"learner_kwargs must be a dict; got {type(learner_kwargs).__name__}")
        names = [f.name for f in dataclasses.fields(learner)]
        unknown = sorted(set(learner_kwargs) - set(names))
        if unknown:
            raise TypeError(f"unknown {type(learner).__name__} field(s) {unknown} in "
                            f"learner_kwargs; allowed: {names}")
        learner = dataclasses.replace(
            learner, **{k: _tuples(v) for k, v in learner_kwargs.items()})
    return learner


class EvoRLFitness(base.Fitness):
    """The fitness of :class:`EvoRLIndividual`: one maximised objective, the mean return."""

    weights = (1.0,)


class EvoRLIndividual(gp.PrimitiveTree):
    """The individual :func:`make_toolbox` builds: a tree with a fitness, learned state and
    statistics.

    A class of this module rather than a ``deap.creator`` one, so that it never meets a
    user's own ``creator.FitnessMax`` or ``creator.Agent`` (a 2-objective ``FitnessMax``
    would not fit), and so that spawned workers can unpickle it.

    :ivar fitness: an :class:`EvoRLFitness`.
    :ivar learned: the learned state (``None`` before the first infancy).
    :ivar stats: the statistics of the last evaluation.
    """

    def __init__(self, content):
        super().__init__(content)
        self.fitness = EvoRLFitness()
        self.learned = None
        self.stats = None


def make_toolbox(
    env_id: str,
    learner="q",
    rewardless: float = 0.0,
    seed: int | None = None,
    *,
    preset: str = "paper",
    workers: int | None = 1,
    ray_address: str | None = None,
    start_method: str | None = None,
    batched: bool = True,
    bins=None,
    ranges=None,
    pset_kwargs: dict | None = None,
    env_kwargs: dict | None = None,
    learner_kwargs: dict | None = None,
    **overrides,
) -> base.Toolbox:
    """A toolbox ready for :func:`~evorl_deap.ea_evorl` (or :func:`evolve`).

    :param env_id: a gymnasium id (the paper's: CartPole-v0, Acrobot-v1, MountainCar-v0), any
        other with a ``Discrete`` action space and a ``Box`` or ``Discrete`` observation
        space, or ``"module:Id-v0"`` (the module is imported first, which registers the id).
    :param learner: ``"q"``, ``"dqn"``, ``"ppo"``, a learner config, or ``None`` (EA-only:
        trees without the ``learn`` node, silent ticks take the pset's default action).
    :param rewardless: share of rewardless state bins during infancy.
    :param seed: the run seed; also chooses the rewardless bins (the same for every individual).
    :param preset: ``"paper"`` (default) or ``"lineage"`` (see the module docstring).
    :param workers: processes for ``toolbox.map`` (1: the builtin ``map``).
    :param ray_address: evaluate as Ray tasks on this cluster (``"auto"``; ``"local"``: here).
    :param batched: also register ``evaluate_population`` (the population-batched
        evaluation, :func:`~evorl_deap.evolution.evaluate_population`), which
        ``ea_evorl`` then uses with one batch per worker; ``False`` keeps the per-individual
        ``evaluate`` path (the reference).
    :param bins: bins per dimension of the rewardless mask (and the Q-table's cells).
    :param ranges: ``(low, high)`` per observation dimension for binning and the instinct's
        thresholds (needed for unbounded dimensions of environments without defaults).
    :param pset_kwargs: passed to :func:`~evorl_deap.make_pset`.
    :param env_kwargs: keyword arguments for ``gym.make``, e.g. ``{"is_slippery": False}`` or
        ``{"max_episode_steps": 100}`` (an id registered without a time limit is capped at
        :data:`~evorl_deap.envs.DEFAULT_MAX_EPISODE_STEPS`).
    :param learner_kwargs: fields of the learner config, e.g. ``{"bins": 4}``; see
        :func:`resolve_learner`.
    :param overrides: any :class:`Preset` field, e.g. ``population_size=10``,
        ``exploration="constant"``.
    :returns: a ``deap.base.Toolbox`` with ``pset``, ``expr``, ``individual``, ``population``,
        ``evaluate`` (``evaluate_population`` if ``batched``), ``mate``, ``mutate`` (the tree),
        ``mutate_learned`` (the learned state; not for EA-only), ``select``, ``map``, ``close``,
        ``settings`` (the resolved :class:`Settings`) and, if ``batched``, ``evaluation_pair``
        (:class:`~evorl_deap.evolution.dispatch.EvaluationPair`: registering another
        ``evaluate`` afterwards switches the batched one off).
    """
    params, config, env_kwargs, method = _resolve(env_id, learner, rewardless, preset, batched,
                                                  learner_kwargs, env_kwargs, overrides)
    pset = _pset_for(env_id, config, bins, ranges, env_kwargs, pset_kwargs)
    toolbox = base.Toolbox()
    toolbox.pset = pset
    toolbox.settings = Settings(env_id, method, config, rewardless, seed, preset, params,
                                workers, ray_address, env_kwargs=env_kwargs)
    lo, hi = params.init_depth
    toolbox.register("expr", gen_bt, pset=pset, min_=lo, max_=hi)
    toolbox.register("individual", tools.initIterate, EvoRLIndividual, toolbox.expr)
    toolbox.register("population", tools.initRepeat, list, toolbox.individual)
    eval_settings = dict(
        pset=pset, env_id=env_id, learner=config, rewardless=rewardless,
        infancy_episodes=params.infancy_episodes, eval_episodes=params.eval_episodes,
        mask_seed=0 if seed is None else seed, bins=bins, ranges=ranges,
        env_kwargs=env_kwargs or None,
    )
    toolbox.register("evaluate", evaluate, **eval_settings)
    if batched:
        toolbox.register("evaluate_population", evaluate_population, **eval_settings)
        toolbox.evaluation_pair = EvaluationPair(toolbox.evaluate, toolbox.evaluate_population)
    _register_variation(toolbox, pset, config, params)
    pmap = make_map(workers, ray_address, start_method)
    toolbox.register("map", pmap)
    toolbox.register("close", getattr(pmap, "close", _noop))
    return toolbox


def _resolve(env_id, learner, rewardless, preset, batched, learner_kwargs, env_kwargs,
             overrides):
    """``make_toolbox``'s arguments checked and resolved: ``(params, learner config,
    env_kwargs, method)``; one clear error for a bad one."""
    if not isinstance(batched, bool):
        raise TypeError(f"batched must be True or False; got {batched!r}")
    check_preset(preset)
    unknown = sorted(set(overrides) - {f.name for f in dataclasses.fields(Preset)})
    if unknown:
        raise TypeError(f"unknown make_toolbox option(s) {unknown}; Preset fields are allowed")
    check_fraction(rewardless, "rewardless")
    params = dataclasses.replace(PRESETS[preset], **overrides)
    config = resolve_learner(learner, params.exploration, learner_kwargs)
    env_kwargs = gym_kwargs_for(env_id, env_kwargs)
    merge = params.merge if isinstance(config, QLearner) else "mean"
    if merge != params.merge:
        params = dataclasses.replace(params, merge=merge)
    method = "ea" if config is None else {QLearner: "eq", DQNLearner: "edqn",
                                          PPOLearner: "eppo"}.get(type(config), "custom")
    return params, config, env_kwargs, method


def _pset_for(env_id, config, bins, ranges, env_kwargs, pset_kwargs):
    """The primitive set of the env's trees (EA-only: without ``learn``), after refusing a
    Q-table too large for memory (its cells are counted, no table is made), before any
    evaluation."""
    probe = make_env(env_id, ranges=ranges, **env_kwargs)
    try:
        if isinstance(config, QLearner):
            config.cells(probe.observation_space, probe.action_space, env_id=env_id,
                         binning=make_binning(probe.observation_space, bins=bins,
                                              ranges=ranges, env_id=env_id))
        pset_kwargs = dict(pset_kwargs or {})
        if ranges is not None:
            pset_kwargs.setdefault("ranges", ranges)
        if config is None and "nodes" not in pset_kwargs:
            pset_kwargs["nodes"] = tuple(n for n in DEFAULT_NODES if n != "learn")
        return make_pset(probe, **pset_kwargs)
    finally:
        probe.close()


def _register_variation(toolbox, pset, config, params) -> None:
    """``mate``, ``mutate`` (the tree), ``mutate_learned`` (the learned state, applied by
    ``ea_evorl`` with ``learned_mutpb`` apart from ``mutate``; not for EA-only), ``select``."""
    limits = {"max_height": params.max_height, "max_size": params.max_size}
    toolbox.register("mate", mate, learner=config, merge=params.merge, **limits)
    toolbox.register("mutate", mutate, pset=pset, **limits)
    if config is not None:
        toolbox.register("mutate_learned", mut_learned, learner=config,
                         indpb=params.learned_indpb)
    toolbox.register("select", tools.selTournament, tournsize=params.tournsize)


def _noop() -> None:
    """Nothing to close for the builtin map."""


def evolve(
    toolbox: base.Toolbox,
    ngen: int | None = None,
    *,
    budget: int | None = None,
    halloffame: int = 1,
    verbose: bool = True,
    population=None,
    **kwargs,
):
    """Run :func:`~evorl_deap.ea_evorl` with the toolbox's resolved settings.

    :param ngen: generations after generation 0 (default: the preset's).
    :param budget: training-episode budget (stops before exceeding it).
    :param halloffame: size of the hall of fame returned.
    :param kwargs: passed to ``ea_evorl`` (``checkpoint``, ``resume``, ``inheritance``, ...).
    :returns: ``(population, logbook, hall_of_fame)``.
    """
    s: Settings = toolbox.settings
    p = s.params
    if population is None:
        if s.seed is not None:
            random.seed(s.seed)  # the initial trees are part of the seeded run
        population = toolbox.population(n=p.population_size)
    hof = tools.HallOfFame(halloffame, similar=same_agent)
    kwargs.setdefault("config", _run_config(s))
    kwargs.setdefault("learned_mutpb", p.learned_mutpb)
    pop, logbook = ea_evorl(
        population, toolbox, p.cxpb, p.mutpb, p.ngen if ngen is None else ngen,
        halloffame=hof, verbose=verbose, seed=s.seed, budget=budget, **kwargs,
    )
    return pop, logbook, hof


def _run_config(s: Settings) -> tuple:
    base = (s.env_id, s.method, repr(s.learner), s.rewardless, s.seed, repr(s.params))
    return base + ((("env_kwargs", sorted(s.env_kwargs.items())),) if s.env_kwargs else ())
