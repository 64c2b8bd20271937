"""``evorl-deap reproduce``: the paper's grid (Tables 1-2) at a chosen scale, then its report.

Finished runs are skipped and unfinished ones resumed, so the same command continues an
interrupted grid; ``--status`` says where the grid stands and runs nothing.
"""

from __future__ import annotations

import sys
from pathlib import Path

from evorl_deap.cli.options import add_parallel, add_trust, check_paths, fraction, positive, scale
from evorl_deap.cli.output import GridBar

__all__ = ["add_parser", "command"]


def add_parser(sub) -> None:
    """Add ``reproduce`` and its options to the subcommands ``sub``."""
    from evorl_deap.evolution import PRESETS
    from evorl_deap.experiments.spec import METHODS

    rep = sub.add_parser("reproduce", help="the paper's grid (Tables 1-2)",
                         description="Run the paper's grid of envs x rewardless shares x "
                         "methods x trials; finished runs are skipped, unfinished resumed.")
    rep.add_argument("--spec", default=None,
                     help="grid spec JSON, or a shipped grid: paper (default) or zoo (RL-only "
                          "DQN and PPO with rl-baselines3-zoo settings)")
    rep.add_argument("--scale", type=scale, default=1.0,
                     help="fraction of the paper's 60,000-episode budget (default 1)")
    rep.add_argument("--trials", type=positive, default=None, help="trials per cell (10)")
    rep.add_argument("--envs", nargs="+", default=None, metavar="ENV")
    rep.add_argument("--methods", nargs="+", default=None, choices=METHODS, metavar="METHOD")
    rep.add_argument("--fractions", nargs="+", type=fraction, default=None,
                     metavar="FRACTION")
    rep.add_argument("--preset", default="paper", choices=sorted(PRESETS),
                     help="paper (default) or lineage")
    rep.add_argument("--population", type=positive, default=None)
    rep.add_argument("--infancy", type=positive, default=None)
    rep.add_argument("--eval-episodes", type=positive, default=None)
    rep.add_argument("--out", default="runs/reproduce", help="root of the run folders")
    rep.add_argument("--report", default=None, metavar="DIR",
                     help="report folder (default <out>/report)")
    rep.add_argument("--no-report", action="store_true")
    rep.add_argument("--quiet", action="store_true")
    rep.add_argument("--status", action="store_true",
                     help="say which cells are finished, running or left, and the time left; "
                     "runs nothing")
    rep.add_argument("--full-budget", action="store_true",
                     help="every run trains its whole budget (default: the grid's rule; the "
                     "paper's grid ends a run when it is solved, as the paper did)")
    rep.add_argument("--no-lockstep", action="store_true",
                     help="run RL-only runs one after another (default: the runs of one env "
                     "and learner train together, each with the results it has alone)")
    rep.add_argument("--group-size", type=positive, default=None, metavar="N",
                     help="at most N runs per lockstep group, a cell's trials together "
                     "(default: all the runs that can share a group, split over the workers)")
    add_trust(rep)
    add_parallel(rep, 1)


def command(args) -> int:
    """Run (or, with ``--status``, describe) the grid; 1 if a run was refused, 130 after
    Ctrl-C, else 0."""
    from evorl_deap.experiments.report import write_report
    from evorl_deap.experiments.spec import expand_grid, load_grid

    check_paths(args)
    grid = load_grid(args.spec)
    configs = expand_grid(
        grid, scale=args.scale, trials=args.trials, envs=args.envs, methods=args.methods,
        fractions=args.fractions, preset=args.preset, population_size=args.population,
        infancy_episodes=args.infancy, eval_episodes=args.eval_episodes,
        stop_when_solved=False if args.full_budget else None,
    )
    root = Path(args.out)
    if args.status:
        from evorl_deap.experiments.status import grid_status

        for line in grid_status(configs, root).lines(workers=args.workers):
            print(line)
        return 0
    if not args.quiet:
        print(f"reproduce: {len(configs)} runs of {configs[0].budget:,} training episodes "
              f"(scale {args.scale:g}, preset {args.preset}"
              f"{', each ending when solved' if configs[0].stop_when_solved else ''}) -> {root}")
    results = _run(args, configs, root)
    if results is None:
        return 130
    skipped = sum(s.startswith("skipped (") for s in results.values())
    refused = [f"{n}: {s}" for n, s in results.items() if s.startswith("skipped:")]
    print(f"reproduce: {len(results) - skipped - len(refused)} run, {skipped} skipped as "
          f"finished, {len(refused)} refused")
    for line in refused:
        print(f"  {line}")
    if not args.no_report:
        written = write_report([root], Path(args.report) if args.report else root / "report",
                               grid)
        print(f"report: {written['report.md']}")
    return 1 if refused else 0


def _run(args, configs, root: Path) -> dict[str, str] | None:
    """:func:`~evorl_deap.experiments.run_grid` with a bar over runs (unless ``--quiet``);
    ``None`` after Ctrl-C."""
    from evorl_deap.experiments.runner import run_grid

    try:
        with GridBar({c.name: c.budget for c in configs}, enabled=not args.quiet) as bar:
            return run_grid(configs, root, workers=args.workers, ray_address=args.ray_address,
                            on_done=bar.done, on_progress=bar.progress,
                            trust_checkpoint=args.trust_checkpoint,
                            lockstep=not args.no_lockstep, group_size=args.group_size)
    except KeyboardInterrupt:
        print(f"\ninterrupted: rerun the same command to continue ({root})", file=sys.stderr)
        return None
