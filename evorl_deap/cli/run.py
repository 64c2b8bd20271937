"""``evorl-deap run``: one configuration into one run folder, then its report.

The options map one to one onto :class:`~evorl_deap.experiments.RunConfig` and
:func:`~evorl_deap.experiments.run_one`; a run stopped by Ctrl-C says whether ``--resume``
can finish it.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from evorl_deap.cli.options import (
    UsageError,
    add_parallel,
    add_trust,
    bins,
    check_paths,
    fraction,
    key_value,
    positive,
)
from evorl_deap.cli.output import print_summary
from evorl_deap.experiments.spec import DEFAULT_BUDGET

__all__ = ["add_parser", "command"]


def add_parser(sub) -> None:
    """Add ``run`` and its options to the subcommands ``sub``."""
    from evorl_deap.evolution import PRESETS
    from evorl_deap.experiments.spec import METHODS

    cores = min(2, os.cpu_count() or 1)
    run = sub.add_parser("run", help="run one configuration into a run folder",
                         description="Run one configuration. With no arguments: eQ-learning "
                         "on CartPole-v0 with 30% rewardless states, "
                         f"{DEFAULT_BUDGET:,} training episodes, the paper's budget "
                         "(about 2 minutes on 2 cores).")
    _add_env(run)
    run.add_argument("--method", default="eq", choices=METHODS,
                     help="ea: EA-only; q/dqn/ppo: RL-only; eq/edqn/eppo: Evo-RL (default eq)")
    run.add_argument("--rewardless", type=fraction, default=0.3, metavar="FRACTION",
                     help="share of rewardless states, 0-1 or 0%%-100%% (default 0.3)")
    run.add_argument("--seed", type=int, default=0, help="run seed (default 0)")
    run.add_argument("--budget", type=positive, default=DEFAULT_BUDGET,
                     help=f"training episodes (default {DEFAULT_BUDGET:,}; the paper: 60,000)")
    run.add_argument("--population", type=positive, default=30, help="individuals (30)")
    run.add_argument("--generations", type=int, default=None,
                     help="cap on generations after generation 0 (default: the budget's)")
    run.add_argument("--infancy", type=positive, default=10,
                     help="training episodes per individual and generation (10)")
    run.add_argument("--eval-episodes", type=positive, default=100,
                     help="greedy maturity episodes per fitness (100)")
    run.add_argument("--preset", default="paper", choices=sorted(PRESETS),
                     help="paper: the paper's evolutionary settings (default); lineage: plus "
                     "exploration by lineage age and the visit-weighted Q merge")
    run.add_argument("--stop-when-solved", action="store_true",
                     help="end the run at its first solved evaluation, as the paper's runs "
                     "ended (default: train the whole budget)")
    run.add_argument("--out", default=None, help="run folder (default runs/<run name>)")
    run.add_argument("--resume", action="store_true", help="continue an unfinished run")
    run.add_argument("--force", action="store_true", help="replace the run in --out")
    run.add_argument("--no-report", action="store_true", help="skip the report")
    run.add_argument("--quiet", action="store_true", help="no progress bar or lines")
    add_trust(run)
    run.add_argument("--tensorboard", default=None, metavar="DIR",
                     help="also log each generation's statistics as TensorBoard events in "
                     "DIR (needs the tensorboard extra)")
    add_parallel(run, cores)


def _add_env(run: argparse.ArgumentParser) -> None:
    """The environment and learner options: ``--env`` to ``--learner-kwargs``."""
    run.add_argument("--env", default="CartPole-v0",
                     help="gymnasium id, or module:Id-v0 to import module first (which "
                     "registers Id-v0); any env with Discrete actions and a Box or Discrete "
                     "observation space (default CartPole-v0)")
    run.add_argument("--env-kwargs", action="append", type=key_value, default=[],
                     metavar="KEY=VALUE",
                     help="keyword argument for gym.make, repeatable; VALUE is JSON or a "
                     "Python literal, else text (e.g. is_slippery=false, map_name=8x8, "
                     "max_episode_steps=50)")
    run.add_argument("--bins", type=bins, default=None, metavar="N[,N...]",
                     help="bins per observation dimension of the rewardless mask and the "
                     "Q-table, one for all or one per dimension (default: by env)")
    run.add_argument("--obs-encoding", default=None, choices=("auto", "none", "one_hot"),
                     help="DQN/PPO input encoding (default auto: one_hot for a Discrete "
                     "observation space)")
    run.add_argument("--learner-kwargs", action="append", type=key_value, default=[],
                     metavar="KEY=VALUE",
                     help="learner config field, repeatable (e.g. hidden=[32,32], "
                     "learning_rate=0.1)")


def _config(args):
    """The :class:`~evorl_deap.experiments.RunConfig` the options describe."""
    from evorl_deap.experiments.spec import RunConfig

    if args.generations is not None and args.generations < 0:
        raise UsageError(f"--generations must be >= 0; got {args.generations}")
    check_paths(args)
    learner_kwargs = dict(args.learner_kwargs)
    if args.obs_encoding is not None:
        if args.method not in ("dqn", "edqn", "ppo", "eppo"):
            raise UsageError(f"--obs-encoding applies to the DQN and PPO methods (dqn, edqn, "
                             f"ppo, eppo); got --method {args.method}")
        learner_kwargs["obs_encoding"] = args.obs_encoding
    return RunConfig(
        env_id=args.env, method=args.method, rewardless=args.rewardless, seed=args.seed,
        budget=args.budget, population_size=args.population, infancy_episodes=args.infancy,
        eval_episodes=args.eval_episodes, preset=args.preset, generations=args.generations,
        env_kwargs=dict(args.env_kwargs), bins=args.bins, learner_kwargs=learner_kwargs,
        stop_when_solved=args.stop_when_solved,
    )


def command(args) -> int:
    """Run the configuration; 0, or 130 after Ctrl-C."""
    from evorl_deap.experiments.report import write_report
    from evorl_deap.experiments.runner import run_one

    config = _config(args)
    out = Path(args.out) if args.out else Path("runs") / config.name
    if not args.quiet:
        print(f"{config.name}: {config.budget:,} training episodes, up to {config.ngen + 1} "
              f"generations -> {out}")
    try:
        summary = run_one(config, out, resume=args.resume, force=args.force,
                          workers=args.workers, ray_address=args.ray_address,
                          progress=not args.quiet, trust_checkpoint=args.trust_checkpoint,
                          tensorboard=args.tensorboard)
    except KeyboardInterrupt:
        print(f"\n{_interrupted(out)}", file=sys.stderr)
        return 130
    print_summary(summary)
    if not args.no_report:
        written = write_report([out], out / "report")
        _claim_report(out, written)
        print(f"report: {written['report.md']}")
    return 0


def _claim_report(folder: Path, written: dict) -> None:
    """Record the report files a run wrote into its folder, so ``--force`` removes them."""
    from evorl_deap.experiments import folder as fs

    root = folder.resolve()
    fs.claim(folder, *(Path(p).resolve().relative_to(root).as_posix()
                       for p in written.values() if root in Path(p).resolve().parents))


def _interrupted(out: Path) -> str:
    from evorl_deap.experiments import folder as fs

    if (out / fs.CHECKPOINT).exists():
        return f"interrupted: {out} is resumable; run the same command with --resume"
    return f"interrupted before the first checkpoint: nothing of {out} was kept; run the " \
        f"same command again to start over"
