"""What one experiment run is, and the paper's grid of them.

A :class:`RunConfig` is one configuration (environment, method, rewardless share, seed, budget,
sizes, preset), validated on construction so the CLI can turn any bad value into one line. The
paper's grid (envs x rewardless shares x methods x trials) ships as ``grid.json`` beside this
module; :func:`expand_grid` turns it, scaled and filtered, into run configurations.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from evorl_deap.envs import env_spec, gym_kwargs_for
from evorl_deap.evolution.toolbox import RENAMED_PRESETS, check_preset, resolve_learner

__all__ = [
    "DEFAULT_BUDGET",
    "EVO_METHODS",
    "GRIDS",
    "METHODS",
    "METHOD_LABELS",
    "RL_EVAL_EVERY",
    "RL_METHODS",
    "RunConfig",
    "expand_grid",
    "load_grid",
]

#: Every method: ``ea`` (EA-only), RL-only learners and their Evo-RL versions.
METHODS: tuple[str, ...] = ("ea", "q", "eq", "dqn", "edqn", "ppo", "eppo")
#: RL-only method -> its learner name.
RL_METHODS: dict[str, str] = {"q": "q", "dqn": "dqn", "ppo": "ppo"}
#: Evo-RL method -> its learner name.
EVO_METHODS: dict[str, str] = {"eq": "q", "edqn": "dqn", "eppo": "ppo"}
#: How reports name the methods (the paper's column titles).
METHOD_LABELS: dict[str, str] = {
    "ea": "EA-only", "q": "Q-learning", "eq": "eQ-learning", "dqn": "DQN", "edqn": "eDQN",
    "ppo": "PPO", "eppo": "ePPO",
}


#: Training episodes of the no-argument ``evorl-deap run``: the paper's 60,000 (200 generations
#: of 30 agents with 10 infancy episodes) of eQ-learning on CartPole-v0 (its time is measured by
#: ``python -m benchmarks``: "full eQ CartPole-v0 budget").
DEFAULT_BUDGET = 60_000

#: Training episodes between an RL-only run's greedy evaluations: the paper's RL-only ``@N``
#: values are multiples of 10 (160, 880, 910, ...), so its RL-only runs were scored at least
#: that often. Each evaluation is the batched maturity (``eval_episodes`` greedy episodes side
#: by side).
RL_EVAL_EVERY = 10


def _check_int(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}; got {value!r}")
    return value


def _json_kwargs(name: str, value: Any) -> dict[str, Any]:
    """``value`` as a dict of JSON values (as a run folder stores it), or a ValueError."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ValueError(f"{name} must be a dict of keyword arguments; got {value!r}")
    bad = [k for k in value if not isinstance(k, str) or not k.isidentifier()]
    if bad:
        raise ValueError(f"{name} keys must be identifiers; got {bad}")
    try:
        return json.loads(json.dumps(value, sort_keys=True, allow_nan=False))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} values must be JSON values (numbers, strings, booleans, "
                         f"null, lists, dicts) so a run folder can record them; {exc}") from None


def _check_bins(value: Any) -> int | tuple[int, ...] | None:
    if value is None:
        return None
    items = [value] if isinstance(value, int) else value
    if isinstance(items, (str, bytes)) or not hasattr(items, "__iter__"):
        raise ValueError(f"bins must be an integer >= 1 or a list of them; got {value!r}")
    items = list(items)
    if not items or any(isinstance(b, bool) or not isinstance(b, int) or b < 1 for b in items):
        raise ValueError(f"bins must be an integer >= 1 or a list of them; got {value!r}")
    return value if isinstance(value, int) else tuple(items)


@dataclass(frozen=True)
class RunConfig:
    """One run: everything that decides its result (workers and output folders do not).

    :param env_id: a registered gymnasium id.
    :param method: one of :data:`METHODS`.
    :param rewardless: share of rewardless state bins during training, in [0, 1].
    :param seed: the run seed (also chooses the rewardless bins).
    :param budget: training episodes (EA-only counts one per evaluation, as the paper does).
    :param population_size: individuals per generation (Evo-RL and EA-only).
    :param infancy_episodes: training episodes per individual and generation (Evo-RL).
    :param eval_episodes: greedy episodes on the true reward that make a fitness.
    :param preset: ``"paper"`` or ``"lineage"`` (see :data:`evorl_deap.PRESETS`); run folders
        written before the rename say ``"default"`` for ``"lineage"`` and are read as such.
    :param generations: cap on generations after generation 0 (``None``: the budget decides).
    :param env_kwargs: keyword arguments for ``gym.make`` (JSON values), e.g.
        ``{"is_slippery": False, "max_episode_steps": 50}``.
    :param bins: bins per observation dimension of the rewardless mask and the Q-table
        (``None``: the defaults, see :func:`~evorl_deap.envs.make_binning`).
    :param learner_kwargs: fields of the learner config (JSON values), e.g.
        ``{"obs_encoding": "one_hot"}`` or ``{"hidden": [32, 32]}``.
    :param stop_when_solved: end the run at its first solved evaluation (the generation's best
        individual, or RL-only's greedy policy, reaching the env's reward threshold), as the
        paper ends its experiments; ``False``: train the whole budget.
    :param variant: a name for the run's own settings (``env_kwargs``, ``bins``,
        ``learner_kwargs``), e.g. ``"zoo"``: reports key cells by :attr:`settings_name`, so
        runs with other settings never pool with the preset's own. Lower-case letters, digits
        and ``-``; empty: the digest of the settings names them.

    ``env_id`` may be ``"module:Id-v0"``: the module is imported (registering the id) wherever
    the run is recreated (``--resume``, ``show``, ``report``, worker processes).
    """

    env_id: str = "CartPole-v0"
    method: str = "eq"
    rewardless: float = 0.3
    seed: int = 0
    budget: int = DEFAULT_BUDGET
    population_size: int = 30
    infancy_episodes: int = 10
    eval_episodes: int = 100
    preset: str = "paper"
    generations: int | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    bins: int | tuple[int, ...] | None = None
    learner_kwargs: dict[str, Any] = field(default_factory=dict)
    stop_when_solved: bool = False
    variant: str = ""

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}; got {self.method!r}")
        env_spec(self.env_id)
        object.__setattr__(self, "env_kwargs", _json_kwargs("env_kwargs", self.env_kwargs))
        gym_kwargs_for(self.env_id, self.env_kwargs)
        object.__setattr__(self, "bins", _check_bins(self.bins))
        object.__setattr__(self, "learner_kwargs",
                           _json_kwargs("learner_kwargs", self.learner_kwargs))
        if self.learner_kwargs:
            if self.method == "ea":
                raise ValueError(f"learner_kwargs {sorted(self.learner_kwargs)} need a learner; "
                                 f"method 'ea' has none")
            try:
                resolve_learner(self.learner, None, self.learner_kwargs)
            except TypeError as exc:
                raise ValueError(str(exc)) from None
        if isinstance(self.rewardless, bool) or not isinstance(self.rewardless, (int, float)) \
                or not 0.0 <= self.rewardless <= 1.0:
            raise ValueError(f"rewardless fraction must be in [0, 1]; got {self.rewardless!r}")
        object.__setattr__(self, "rewardless", float(self.rewardless))
        _check_int("seed", self.seed, 0)
        _check_int("budget", self.budget, 1)
        _check_int("population", self.population_size, 2)
        _check_int("infancy episodes", self.infancy_episodes, 1)
        _check_int("eval episodes", self.eval_episodes, 1)
        if self.generations is not None:
            _check_int("generations", self.generations, 0)
        check_preset(self.preset)
        if not isinstance(self.stop_when_solved, bool):
            raise ValueError(f"stop_when_solved must be true or false; got "
                             f"{self.stop_when_solved!r}")
        if not isinstance(self.variant, str) or not re.fullmatch(r"[a-z0-9-]*", self.variant):
            raise ValueError(f"variant must be lower-case letters, digits and '-'; got "
                             f"{self.variant!r}")
        if self.variant and not self._own_settings():
            raise ValueError(f"variant {self.variant!r} names settings, but the run has none of "
                             f"its own (env_kwargs, bins or learner_kwargs)")
        if self.budget < self.generation_cost:
            raise ValueError(
                f"budget {self.budget} cannot fit one generation of method {self.method} "
                f"({self.generation_cost} training episodes); raise it or shrink the population"
            )

    @property
    def family(self) -> str:
        """``"ea"``, ``"rl"`` or ``"evo"``."""
        return "ea" if self.method == "ea" else "rl" if self.method in RL_METHODS else "evo"

    @property
    def learner(self) -> str | None:
        """The learner name (``"q"``, ``"dqn"``, ``"ppo"``), ``None`` for EA-only."""
        return RL_METHODS.get(self.method) or EVO_METHODS.get(self.method)

    @property
    def generation_cost(self) -> int:
        """Training episodes of one generation (RL-only: of one evaluation point)."""
        if self.family == "ea":
            return self.population_size
        return self.population_size * self.infancy_episodes

    @property
    def eval_every(self) -> int:
        """Training episodes between greedy evaluations: RL-only every :data:`RL_EVAL_EVERY`
        (or every generation cost, if smaller); Evo-RL and EA-only once per generation."""
        if self.family == "rl":
            return min(RL_EVAL_EVERY, self.generation_cost, self.budget)
        return self.generation_cost

    @property
    def ngen(self) -> int:
        """Generations after generation 0 that the budget allows (and the cap keeps)."""
        n = self.budget // self.generation_cost - 1
        return n if self.generations is None else min(n, self.generations)

    def _own_settings(self) -> dict[str, Any]:
        return {k: v for k, v in (("env_kwargs", self.env_kwargs), ("bins", self.bins),
                                  ("learner_kwargs", self.learner_kwargs)) if v}

    def _digest(self) -> str:
        extra = self._own_settings()
        if self.variant:
            extra["variant"] = self.variant
        return hashlib.sha256(json.dumps(extra, sort_keys=True).encode()).hexdigest()[:6]

    @property
    def name(self) -> str:
        """A folder name that identifies the run within a grid; runs with ``env_kwargs``,
        ``bins`` or ``learner_kwargs`` end in ``-k`` and a digest of them (and of the
        ``variant``), runs that stop when solved in ``-stop``."""
        env = self.env_id.replace("/", "_").replace(":", "_")
        name = f"{env}-{self.method}-r{round(self.rewardless * 100):02d}-{self.preset}-s{self.seed}"
        if self._own_settings():
            name += "-k" + self._digest()
        return name + ("-stop" if self.stop_when_solved else "")

    @property
    def settings_name(self) -> str:
        """The name reports give this run's settings: the preset, then ``/`` and the
        ``variant`` (or ``k`` and the settings' digest) for a run with settings of its own."""
        if not self._own_settings():
            return self.preset
        return f"{self.preset}/{self.variant or 'k' + self._digest()}"

    @property
    def toolbox_kwargs(self) -> dict[str, Any]:
        """The environment and learner settings as :func:`~evorl_deap.make_toolbox` takes
        them (``env_kwargs``, ``bins``, ``learner_kwargs``)."""
        return {"env_kwargs": dict(self.env_kwargs) or None, "bins": self.bins,
                "learner_kwargs": dict(self.learner_kwargs) or None}

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunConfig:
        """The inverse of :meth:`to_dict`; unknown keys are a ValueError."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown run config key(s) {unknown}; allowed: {sorted(names)}")
        data = dict(data)
        if data.get("preset") in RENAMED_PRESETS:
            data["preset"] = RENAMED_PRESETS[data["preset"]]
        return cls(**data)


#: The grids this package ships, by the name ``load_grid`` (and ``reproduce --spec``) takes.
GRIDS = {"paper": "grid.json", "zoo": "zoo_grid.json"}


def load_grid(path: str | Path | None = None) -> dict[str, Any]:
    """The grid spec: a shipped grid by name (:data:`GRIDS`; ``None``: the paper's), or a
    JSON file of the same shape."""
    if path is None or path in GRIDS:
        name = GRIDS[path or "paper"]
        text = resources.files("evorl_deap.experiments").joinpath(name).read_text()
    else:
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise ValueError(f"cannot read grid spec {path}: {exc.strerror} (shipped grids: "
                             f"{', '.join(GRIDS)})") from None
    try:
        spec = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"grid spec {path} is not valid JSON: {exc}") from None
    for key in ("budget", "trials", "methods", "envs"):
        if key not in spec:
            raise ValueError(f"grid spec {path or 'grid.json'} lacks the key {key!r}")
    _check_settings(spec)
    return spec


def _check_settings(spec: dict[str, Any]) -> None:
    """A grid's ``learner_kwargs`` map env ids to methods to learner config fields; each env
    and method must be the grid's own, and each method one with a learner."""
    table = spec.get("learner_kwargs", {})
    if not isinstance(table, dict):
        raise ValueError("grid spec learner_kwargs must map env ids to methods to fields")
    for env_id, by_method in table.items():
        if env_id not in spec["envs"] or not isinstance(by_method, dict):
            raise ValueError(f"grid spec learner_kwargs names env {env_id!r}, which the grid "
                             f"does not run (its envs: {', '.join(spec['envs'])})")
        for method, kwargs in by_method.items():
            if method not in spec["methods"] or method == "ea" or not isinstance(kwargs, dict):
                raise ValueError(f"grid spec learner_kwargs[{env_id!r}] names method "
                                 f"{method!r}; it needs one of the grid's learner methods "
                                 f"and a dict of fields")


def _pick(name: str, wanted: list | None, allowed: list) -> list:
    if wanted is None:
        return list(allowed)
    bad = [w for w in wanted if w not in allowed]
    if bad:
        raise ValueError(f"{name} {bad} not in the grid; allowed: {', '.join(map(str, allowed))}")
    return [a for a in allowed if a in wanted]


def expand_grid(
    spec: dict[str, Any] | None = None,
    *,
    scale: float = 1.0,
    trials: int | None = None,
    envs: list[str] | None = None,
    methods: list[str] | None = None,
    fractions: list[float] | None = None,
    preset: str = "paper",
    population_size: int | None = None,
    infancy_episodes: int | None = None,
    eval_episodes: int | None = None,
    stop_when_solved: bool | None = None,
) -> list[RunConfig]:
    """The runs of a grid, in a fixed order (env, fraction, method, trial).

    EA-only never trains a learner, so the rewardless share cannot change it: it runs once per
    trial at share 0 and reports show those runs in every row.

    :param scale: fraction of the grid's budget, in (0, 1].
    :param trials: trials per cell (default: the grid's); trial ``t`` uses seed ``t``.
    :param envs: keep only these env ids; ``methods`` and ``fractions`` likewise.
    :param fractions: rewardless shares to keep (each env keeps those it has).
    :param stop_when_solved: whether runs end when solved (default: the grid's
        ``stop_when_solved``, ``true`` in the paper's grid; absent: ``False``).

    A grid may give learner settings per env and method (``"learner_kwargs": {env: {method:
    {field: value}}}``) and name them (``"variant"``); its runs carry both.
    """
    spec = load_grid() if spec is None else spec
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) \
            or not (0.0 < scale <= 1.0) or math.isnan(scale):
        raise ValueError(f"scale must be in (0, 1]; got {scale!r}")
    trials = spec["trials"] if trials is None else _check_int("trials", trials, 1)
    env_ids = _pick("envs", envs, list(spec["envs"]))
    chosen = _pick("methods", methods, list(spec["methods"]))
    if fractions is not None:
        for f in fractions:
            if not 0.0 <= f <= 1.0:
                raise ValueError(f"rewardless fraction must be in [0, 1]; got {f!r}")
    sizes = {
        "population_size": population_size or spec.get("population_size", 30),
        "infancy_episodes": infancy_episodes or spec.get("infancy_episodes", 10),
        "eval_episodes": eval_episodes or spec.get("eval_episodes", 100),
    }
    if stop_when_solved is None:
        stop_when_solved = spec.get("stop_when_solved", False)
    budget = max(int(round(spec["budget"] * scale)), 1)
    settings = spec.get("learner_kwargs", {})
    runs: list[RunConfig] = []
    for env_id in env_ids:
        shares = [float(f) for f in spec["envs"][env_id]]
        if fractions is not None:
            shares = [f for f in shares if any(math.isclose(f, w) for w in fractions)]
        for share in shares:
            for method in chosen:
                if method == "ea" and share != shares[0]:
                    continue
                own = settings.get(env_id, {}).get(method, {})
                for t in range(trials):
                    runs.append(RunConfig(
                        env_id=env_id, method=method, rewardless=0.0 if method == "ea" else share,
                        seed=t, budget=budget, preset=preset, stop_when_solved=stop_when_solved,
                        learner_kwargs=own, variant=spec.get("variant", "") if own else "",
                        **sizes,
                    ))
    if not runs:
        raise ValueError("the grid selection holds no runs; check --envs, --methods, --fractions")
    return runs
