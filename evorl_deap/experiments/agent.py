"""An evolved agent to keep: save an in-memory individual to a folder, load it, use it.

:class:`Agent` is a :class:`~evorl_deap.experiments.Policy` made from an individual and the
toolbox that evaluated it. :meth:`Agent.save` writes the files a run folder keeps of its best
agent (``config.json``, ``summary.json``, ``best_tree.txt`` with its text, DOT and PNG
renderings, ``best_learned.npz``: plain files, no pickle), so ``evorl-deap show FOLDER``,
:func:`~evorl_deap.experiments.load_policy` and :meth:`Agent.load` all read it back. In its
summary, "episodes" are the training episodes of the agent's lineage.
"""

from __future__ import annotations

from pathlib import Path

from evorl_deap.bt import render
from evorl_deap.evolution.toolbox import resolve_learner
from evorl_deap.experiments import folder as fs
from evorl_deap.experiments.policy import Policy, load_policy, read_tree, run_pset
from evorl_deap.experiments.spec import RunConfig
from evorl_deap.learners import save_state

__all__ = ["Agent"]


class Agent(Policy):
    """A policy that can be saved: ``Agent.from_individual(ind, toolbox).save(folder)``.

    The other parameters are :class:`~evorl_deap.experiments.Policy`'s.

    :param fitness: the agent's fitness (``None``: unknown).
    :param stats: its last evaluation's statistics.
    """

    def __init__(self, config: RunConfig, tree: str | None, learned: dict | None, *,
                 pset=None, learner=None, fitness: float | None = None,
                 stats: dict | None = None):
        super().__init__(config, tree, learned, pset=pset, learner=learner)
        self.fitness = None if fitness is None else float(fitness)
        self.stats = dict(stats or {})

    @classmethod
    def from_individual(cls, individual, toolbox) -> Agent:
        """The agent of ``individual`` (a tree with ``learned`` and ``fitness``), as
        ``toolbox`` (from :func:`~evorl_deap.make_toolbox`) evaluated it.

        :raises ValueError: if the toolbox's learner is not one a run folder can name (a
            custom learner class), or if its pset or learner settings differ from the
            defaults that :func:`~evorl_deap.experiments.load_policy` rebuilds.
        """
        s = getattr(toolbox, "settings", None)
        if s is None:
            raise ValueError("toolbox must come from make_toolbox (it has no .settings)")
        if s.method == "custom":
            raise ValueError(f"a saved agent names its learner as q, dqn or ppo; got the "
                             f"custom learner {s.learner!r}")
        config = RunConfig(
            env_id=s.env_id, method=s.method, rewardless=s.rewardless,
            seed=0 if s.seed is None else s.seed, population_size=s.params.population_size,
            infancy_episodes=s.params.infancy_episodes, eval_episodes=s.params.eval_episodes,
            preset=s.preset, budget=max(s.params.population_size * s.params.infancy_episodes,
                                        s.params.population_size),
        )
        if run_pset(config).bt_spec != toolbox.pset.bt_spec:
            raise ValueError(
                "the toolbox's pset differs from make_toolbox's default for "
                f"{s.env_id} (pset_kwargs or ranges were given): a saved agent could not be "
                "read back with it"
            )
        if s.learner is not None and s.learner != resolve_learner(config.learner,
                                                                  s.params.exploration):
            raise ValueError(f"the toolbox's learner {s.learner!r} differs from the default "
                             f"{config.learner!r} learner that a saved agent is rebuilt with")
        fitness = individual.fitness.values[0] if individual.fitness.valid else None
        return cls(config, str(individual), getattr(individual, "learned", None),
                   pset=toolbox.pset, learner=s.learner, fitness=fitness,
                   stats=getattr(individual, "stats", None))

    @classmethod
    def load(cls, folder: str | Path) -> Agent:
        """The agent saved in ``folder`` (or a finished run folder's best agent)."""
        policy = load_policy(folder)
        summary = fs.read_summary(folder)
        return cls(policy.config, policy.tree, policy.learned, pset=policy.pset,
                   fitness=summary.get("best_fitness", summary.get("final_best")),
                   stats={"instinct_ratio": summary.get("best_instinct_ratio", 0.0),
                          "solved": bool(summary.get("solved", False))})

    def save(self, folder: str | Path) -> Path:
        """Write the agent into ``folder`` (created; files of an earlier save replaced).

        :raises FolderError: if ``folder`` holds something other than a saved agent or run.
        """
        folder = Path(folder)
        if folder.exists() and any(folder.iterdir()) and not (folder / fs.CONFIG).exists():
            raise fs.FolderError(f"{folder} is not empty and holds no run or agent; choose "
                                 f"another folder")
        folder.mkdir(parents=True, exist_ok=True)
        learned_file = folder / fs.LEARNED
        for stale in (learned_file, folder / fs.TREE_PNG):
            stale.unlink(missing_ok=True)
        from evorl_deap import __version__

        fs.write_json(folder / fs.CONFIG, {
            "run": self.config.to_dict(), "name": self.config.name, "kind": "saved agent",
            "family": self.config.family, "evorl_deap": __version__,
        })
        if self.tree is not None:
            (folder / fs.TREE).write_text(self.tree + "\n")
            (folder / fs.TREE_RENDER).write_text(render(self.tree, self.pset) + "\n")
            (folder / fs.TREE_DOT).write_text(render(self.tree, self.pset, fmt="dot") + "\n")
            fs.write_tree_picture(folder, self.tree, self.pset)
        if self.learned is not None:
            save_state(learned_file, self.learned)
        stats, fitness = self.stats, self.fitness
        age = float(self.learned["age"]) if self.learned and "age" in self.learned else 0.0
        fs.write_json(folder / fs.SUMMARY, {
            "name": self.config.name, "status": "saved agent", **self.config.to_dict(),
            "generations": 0, "episodes": int(age), "final_best": fitness,
            "final_instinct_ratio": float(stats.get("instinct_ratio", 0.0)),
            "solved": bool(stats.get("solved", False)), "solved_at": None,
            "best_fitness": fitness, "best_tree": self.tree,
            "best_instinct_ratio": float(stats.get("instinct_ratio", 0.0)),
            "best_size": 0 if self.tree is None else len(read_tree(self.tree, self.pset)),
        })
        return folder
