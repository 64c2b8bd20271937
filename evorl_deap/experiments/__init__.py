"""Experiments: the paper's grid, run folders, reports (tables and figures), agent loading.

* :class:`RunConfig` / :func:`expand_grid`: one run, and the paper's Tables 1-2 grid
  (``grid.json``, shipped with the package);
* :func:`run_one` / :func:`run_grid`: run into run folders (resumable, skips finished runs);
* :func:`export_runs`: the compact files of finished runs (what a repository keeps);
* :func:`write_report`: tables (Markdown + CSV, significance tests) and figures;
* :func:`rescore` / :func:`rescore_seed`: a run's final agent on fresh episodes;
* :func:`load_policy`: a run's best agent as a callable policy that can roll out, film and
  ``predict`` as Stable-Baselines3 does; :class:`Agent`: an in-memory individual saved to a
  folder that ``evorl-deap show`` and ``load_policy`` read.
"""

from evorl_deap.experiments.agent import Agent
from evorl_deap.experiments.export import export_runs
from evorl_deap.experiments.families import CHECKPOINT_SECONDS
from evorl_deap.experiments.folder import FolderError, find_runs, read_logbook, read_summary
from evorl_deap.experiments.policy import Policy, load_policy
from evorl_deap.experiments.report import write_report
from evorl_deap.experiments.rescoring import rescore, rescore_seed
from evorl_deap.experiments.runner import run_grid, run_one
from evorl_deap.experiments.spec import (
    DEFAULT_BUDGET,
    METHODS,
    RunConfig,
    expand_grid,
    load_grid,
)

__all__ = [
    "Agent",
    "CHECKPOINT_SECONDS",
    "DEFAULT_BUDGET",
    "FolderError",
    "METHODS",
    "Policy",
    "RunConfig",
    "expand_grid",
    "export_runs",
    "find_runs",
    "load_grid",
    "load_policy",
    "read_logbook",
    "read_summary",
    "rescore",
    "rescore_seed",
    "run_grid",
    "run_one",
    "write_report",
]
