"""The ``evorl-deap`` command: ``run``, ``reproduce``, ``report`` and ``show``.

``evorl-deap run`` with no arguments evolves eQ-learning agents on CartPole-v0 with 30%
rewardless states for the paper's budget (about 2 minutes on 2 cores) and writes a report;
``reproduce`` runs the paper's grid (Tables 1-2) at a chosen scale; ``report`` turns run
folders into tables and figures; ``show`` prints a run's summary and best instinct, and can
roll the agent out. Bad input, an unreadable or unwritable file, a forged checkpoint or a
dead worker gets one line on stderr and exit status 2, with nothing written before the inputs
are checked; Ctrl-C leaves a run that ``--resume`` finishes (status 130).
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from evorl_deap.experiments.spec import DEFAULT_BUDGET

__all__ = ["DEFAULT_BUDGET", "EXIT_GRACE_SECONDS", "build_parser", "entry", "main"]

_PROG = "evorl-deap"


class UsageError(Exception):
    """Bad command-line input, reported as one line."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block) that main() turns into status 2."""

    def error(self, message: str):
        raise UsageError(message)


def _fraction(text: str) -> float:
    try:
        value = float(text.rstrip("%")) / (100.0 if text.endswith("%") else 1.0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1] (or 0%-100%); got {text!r}")
    return value


def _positive(text: str) -> int:
    try:
        value = int(text.replace(",", "").replace("_", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1; got {text!r}")
    return value


def _scale(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 1]; got {text!r}")
    return value


def _add_trust(p: argparse.ArgumentParser) -> None:
    p.add_argument("--trust-checkpoint", action="store_true",
                   help="resume from a checkpoint signed with another key (one you moved "
                   "from another machine); it is unpickled, so only for files you trust")


def _check_paths(args) -> None:
    """One-line refusals of path options before anything runs: empty paths, and
    ``--resume`` with ``--force``."""
    for option in ("out", "report", "spec"):
        value = getattr(args, option, None)
        if value is not None and not str(value).strip():
            raise UsageError(f"--{option} must name a path; got an empty string")
    for option in ("run", "runs"):
        values = getattr(args, option, None)
        values = [values] if isinstance(values, str) else values or []
        if any(not str(v).strip() for v in values):
            raise UsageError(f"{option.upper().rstrip('S')} must name a folder; got an empty "
                             f"string")
    if getattr(args, "resume", False) and getattr(args, "force", False):
        raise UsageError("--resume and --force exclude each other: --resume continues the run "
                         "in --out, --force replaces it; pass one")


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


def _value(text: str):
    """A command-line value: JSON (``false``, ``3``, ``[4, 4]``, ``"x"``), else a Python
    literal (``False``, ``(4, 4)``), else the text itself (``8x8``). Never evaluated as code."""
    try:
        return json.loads(text)
    except ValueError:
        pass
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
        return text


def _key_value(text: str) -> tuple[str, object]:
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key.isidentifier():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE with an identifier KEY; got {text!r}")
    return key, _value(value.strip())


def _bins(text: str):
    try:
        counts = [int(part) for part in text.replace(" ", "").split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer or integers separated by commas; "
                                         f"got {text!r}") from None
    if any(c < 1 for c in counts):
        raise argparse.ArgumentTypeError(f"bins must be >= 1; got {text!r}")
    return counts[0] if len(counts) == 1 else tuple(counts)


def _add_parallel(p: argparse.ArgumentParser, default_workers: int) -> None:
    g = p.add_argument_group("parallelism")
    g.add_argument("--workers", type=_positive, default=default_workers,
                   help=f"worker processes (default {default_workers})")
    g.add_argument("--ray-address", default=None, metavar="ADDR",
                   help='run on a Ray cluster ("auto", "ray://host:10001", or "local")')


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser (``evorl-deap --help``)."""
    from evorl_deap import __version__
    from evorl_deap.evolution import PRESETS
    from evorl_deap.experiments.spec import METHODS

    cores = min(2, os.cpu_count() or 1)
    parser = _Parser(prog=_PROG, description="Evo-RL for DEAP: run, reproduce and report "
                     "the paper's experiments.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    run = sub.add_parser("run", help="run one configuration into a run folder",
                         description="Run one configuration. With no arguments: eQ-learning "
                         "on CartPole-v0 with 30% rewardless states, "
                         f"{DEFAULT_BUDGET:,} training episodes, the paper's budget "
                         "(about 2 minutes on 2 cores).")
    run.add_argument("--env", default="CartPole-v0",
                     help="gymnasium id, or module:Id-v0 to import module first (which "
                     "registers Id-v0); any env with Discrete actions and a Box or Discrete "
                     "observation space (default CartPole-v0)")
    run.add_argument("--env-kwargs", action="append", type=_key_value, default=[],
                     metavar="KEY=VALUE",
                     help="keyword argument for gym.make, repeatable; VALUE is JSON or a "
                     "Python literal, else text (e.g. is_slippery=false, map_name=8x8, "
                     "max_episode_steps=50)")
    run.add_argument("--bins", type=_bins, default=None, metavar="N[,N...]",
                     help="bins per observation dimension of the rewardless mask and the "
                     "Q-table, one for all or one per dimension (default: by env)")
    run.add_argument("--obs-encoding", default=None, choices=("auto", "none", "one_hot"),
                     help="DQN/PPO input encoding (default auto: one_hot for a Discrete "
                     "observation space)")
    run.add_argument("--learner-kwargs", action="append", type=_key_value, default=[],
                     metavar="KEY=VALUE",
                     help="learner config field, repeatable (e.g. hidden=[32,32], "
                     "learning_rate=0.1)")
    run.add_argument("--method", default="eq", choices=METHODS,
                     help="ea: EA-only; q/dqn/ppo: RL-only; eq/edqn/eppo: Evo-RL (default eq)")
    run.add_argument("--rewardless", type=_fraction, default=0.3, metavar="FRACTION",
                     help="share of rewardless states, 0-1 or 0%%-100%% (default 0.3)")
    run.add_argument("--seed", type=int, default=0, help="run seed (default 0)")
    run.add_argument("--budget", type=_positive, default=DEFAULT_BUDGET,
                     help=f"training episodes (default {DEFAULT_BUDGET:,}; the paper: 60,000)")
    run.add_argument("--population", type=_positive, default=30, help="individuals (30)")
    run.add_argument("--generations", type=int, default=None,
                     help="cap on generations after generation 0 (default: the budget's)")
    run.add_argument("--infancy", type=_positive, default=10,
                     help="training episodes per individual and generation (10)")
    run.add_argument("--eval-episodes", type=_positive, default=100,
                     help="greedy maturity episodes per fitness (100)")
    run.add_argument("--preset", default="default", choices=sorted(PRESETS),
                     help="paper: the paper's settings; default: ours, with the measured "
                     "improvements (default)")
    run.add_argument("--out", default=None, help="run folder (default runs/<run name>)")
    run.add_argument("--resume", action="store_true", help="continue an unfinished run")
    run.add_argument("--force", action="store_true", help="replace the run in --out")
    run.add_argument("--no-report", action="store_true", help="skip the report")
    run.add_argument("--quiet", action="store_true", help="no progress bar or lines")
    _add_trust(run)
    run.add_argument("--tensorboard", default=None, metavar="DIR",
                     help="also log each generation's statistics as TensorBoard events in "
                     "DIR (needs the tensorboard extra)")
    _add_parallel(run, cores)

    rep = sub.add_parser("reproduce", help="the paper's grid (Tables 1-2)",
                         description="Run the paper's grid of envs x rewardless shares x "
                         "methods x trials; finished runs are skipped, unfinished resumed.")
    rep.add_argument("--spec", default=None, help="grid spec JSON (default: the paper's)")
    rep.add_argument("--scale", type=_scale, default=1.0,
                     help="fraction of the paper's 60,000-episode budget (default 1)")
    rep.add_argument("--trials", type=_positive, default=None, help="trials per cell (10)")
    rep.add_argument("--envs", nargs="+", default=None, metavar="ENV")
    rep.add_argument("--methods", nargs="+", default=None, choices=METHODS, metavar="METHOD")
    rep.add_argument("--fractions", nargs="+", type=_fraction, default=None,
                     metavar="FRACTION")
    rep.add_argument("--preset", default="paper", choices=sorted(PRESETS),
                     help="paper (default) or default")
    rep.add_argument("--population", type=_positive, default=None)
    rep.add_argument("--infancy", type=_positive, default=None)
    rep.add_argument("--eval-episodes", type=_positive, default=None)
    rep.add_argument("--out", default="runs/reproduce", help="root of the run folders")
    rep.add_argument("--report", default=None, metavar="DIR",
                     help="report folder (default <out>/report)")
    rep.add_argument("--no-report", action="store_true")
    rep.add_argument("--quiet", action="store_true")
    rep.add_argument("--status", action="store_true",
                     help="say which cells are finished, running or left, and the time left; "
                     "runs nothing")
    _add_trust(rep)
    _add_parallel(rep, 1)

    show_report = sub.add_parser("report", help="tables and figures from run folders")
    show_report.add_argument("runs", nargs="+", metavar="RUN",
                             help="run folders, or folders holding them")
    show_report.add_argument("--out", default="report", help="report folder (default report)")

    show = sub.add_parser("show", help="a run's summary and best instinct")
    show.add_argument("run", metavar="RUN", help="a run folder")
    show.add_argument("--episodes", type=int, default=0,
                      help="roll the best agent out for this many episodes")
    show.add_argument("--render", action="store_true", help="render the roll-out in a window")
    show.add_argument("--video", default=None, metavar="FILE",
                      help="film the roll-out (--episodes, default 1) into FILE.mp4 or "
                      "FILE.gif (needs the video extra)")
    return parser


def _cmd_run(args) -> int:
    from evorl_deap.experiments.report import write_report
    from evorl_deap.experiments.runner import run_one
    from evorl_deap.experiments.spec import RunConfig

    if args.generations is not None and args.generations < 0:
        raise UsageError(f"--generations must be >= 0; got {args.generations}")
    _check_paths(args)
    learner_kwargs = dict(args.learner_kwargs)
    if args.obs_encoding is not None:
        if args.method not in ("dqn", "edqn", "ppo", "eppo"):
            raise UsageError(f"--obs-encoding applies to the DQN and PPO methods (dqn, edqn, "
                             f"ppo, eppo); got --method {args.method}")
        learner_kwargs["obs_encoding"] = args.obs_encoding
    config = RunConfig(
        env_id=args.env, method=args.method, rewardless=args.rewardless, seed=args.seed,
        budget=args.budget, population_size=args.population, infancy_episodes=args.infancy,
        eval_episodes=args.eval_episodes, preset=args.preset, generations=args.generations,
        env_kwargs=dict(args.env_kwargs), bins=args.bins, learner_kwargs=learner_kwargs,
    )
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
    _print_summary(summary)
    if not args.no_report:
        written = write_report([out], out / "report")
        _claim_report(out, written)
        print(f"report: {written['report.md']}")
    return 0


def _print_summary(summary: dict) -> None:
    name = _printable(str(summary["name"]))
    print(f"{name}: final best {summary['final_best']:.2f} ({_solved(summary)}), "
          f"{summary['episodes']:,} training episodes, {summary['generations']} generations, "
          f"population instinct ratio {summary['final_instinct_ratio'] or 0.0:.2f}")
    if summary.get("best_tree"):
        print(f"best instinct: {_printable(str(summary['best_tree']))}")


def _solved(summary: dict) -> str:
    """``solved at N episodes``, ``not solved``, or, for a run whose best reached the
    threshold and then fell below it, ``not solved: reached T at N episodes, then fell below``."""
    at = summary.get("solved_at")
    if summary["solved"]:
        return f"solved at {at:,} episodes" if isinstance(at, int) else "solved"
    if isinstance(at, int):
        threshold = summary.get("reward_threshold")
        reached = f"reached {threshold:g}" if isinstance(threshold, (int, float)) else \
            "reached the threshold"
        return f"not solved: {reached} at {at:,} episodes, then fell below"
    return "not solved"


def _cmd_reproduce(args) -> int:
    from evorl_deap.experiments.report import write_report
    from evorl_deap.experiments.runner import run_grid
    from evorl_deap.experiments.spec import expand_grid, load_grid

    _check_paths(args)
    grid = load_grid(args.spec)
    configs = expand_grid(
        grid, scale=args.scale, trials=args.trials, envs=args.envs, methods=args.methods,
        fractions=args.fractions, preset=args.preset, population_size=args.population,
        infancy_episodes=args.infancy, eval_episodes=args.eval_episodes,
    )
    root = Path(args.out)
    if args.status:
        from evorl_deap.experiments.status import grid_status

        for line in grid_status(configs, root).lines(workers=args.workers):
            print(line)
        return 0
    if not args.quiet:
        print(f"reproduce: {len(configs)} runs of {configs[0].budget:,} training episodes "
              f"(scale {args.scale:g}, preset {args.preset}) -> {root}")
    bar = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(total=len(configs), unit="run", file=sys.stderr, dynamic_ncols=True)

    def on_done(name: str, status: str) -> None:
        if bar is not None:
            bar.write(f"{name}: {status}", file=sys.stdout)
            bar.update(1)

    try:
        results = run_grid(configs, root, workers=args.workers, ray_address=args.ray_address,
                           on_done=on_done, trust_checkpoint=args.trust_checkpoint)
    except KeyboardInterrupt:
        print(f"\ninterrupted: rerun the same command to continue ({root})", file=sys.stderr)
        return 130
    finally:
        if bar is not None:
            bar.close()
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


def _cmd_report(args) -> int:
    from evorl_deap.experiments.report import write_report

    _check_paths(args)
    written = write_report(args.runs, args.out)
    for name in sorted(written):
        print(written[name])
    return 0


def _cmd_show(args) -> int:
    from evorl_deap.experiments import folder as fs
    from evorl_deap.experiments.policy import load_policy

    _check_paths(args)
    if args.episodes < 0:
        raise UsageError(f"--episodes must be >= 0; got {args.episodes}")
    if args.video is not None and Path(args.video).suffix.lower() not in (".mp4", ".gif"):
        raise UsageError(f"--video must name a .mp4 or .gif file; got {args.video!r}")
    folder = Path(args.run)
    config = fs.read_config(folder)
    summary = fs.read_summary(folder)
    print(f"run {folder}: {config.env_id}, method {config.method}, "
          f"{config.rewardless:.0%} rewardless, seed {config.seed}, preset {config.preset}")
    settings = {k: v for k, v in config.toolbox_kwargs.items() if v}
    if settings:
        print("settings: " + ", ".join(f"{k} {json.dumps(v)}" for k, v in settings.items()))
    _print_summary(summary)
    render = folder / fs.TREE_RENDER
    if render.exists():
        print(_printable(render.read_text(encoding="utf-8", errors="replace")).rstrip())
    if args.video is not None:
        result = load_policy(folder).record_video(args.video, max(args.episodes, 1))
        _print_rollout(result)
        print(f"video: {result['path']}")
    elif args.episodes:
        policy = load_policy(folder)
        _print_rollout(policy.rollout(args.episodes,
                                      render_mode="human" if args.render else None))
    return 0


def _printable(text: str) -> str:
    """``text`` without control characters (a shared file must not drive the terminal)."""
    return "".join(c if c.isprintable() or c in "\n\t" else "?" for c in text)


def _print_rollout(result: dict) -> None:
    returns = ", ".join(f"{r:.1f}" for r in result["returns"])
    print(f"roll-out returns: {returns} (instinct ratio {result['instinct_ratio']:.2f})")


def _error(exc: BaseException) -> None:
    if isinstance(exc, OSError) and exc.filename is not None:
        text = f"{exc.filename}: {exc.strerror or exc}"
    else:
        text = str(exc)
    print(f"{_PROG}: error: {_printable(' '.join(text.split()))}", file=sys.stderr)


_COMMANDS = {"run": _cmd_run, "reproduce": _cmd_reproduce, "report": _cmd_report,
             "show": _cmd_show}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``evorl-deap`` and ``python -m evorl_deap``; returns the exit status."""
    from evorl_deap.evolution import CheckpointError, EvaluationError, WorkerError
    from evorl_deap.experiments.folder import FolderError

    os.environ.setdefault("MPLBACKEND", "Agg")
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        parser = build_parser()
        args = parser.parse_args(argv or ["run"])
        return _COMMANDS[args.command](args)
    except SystemExit as exc:  # --help and --version
        return exc.code if isinstance(exc.code, int) else 0
    except (UsageError, FolderError, CheckpointError, WorkerError, ValueError,
            TypeError, OSError) as exc:
        _error(exc)
        return 2
    except EvaluationError as exc:
        _error(exc)
        return 1
    except ImportError as exc:  # e.g. rendering without pygame
        _error(exc)
        return 1
    except KeyboardInterrupt:
        print(f"\n{_PROG}: interrupted", file=sys.stderr)
        return 130


#: Seconds the interpreter may take to shut down after the command ends before the process
#: exits anyway (see :func:`entry`).
EXIT_GRACE_SECONDS = 10.0


def _force_exit(code: int) -> None:
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def entry() -> None:
    """The console entry point (``evorl-deap``, ``python -m evorl_deap``): :func:`main`, then
    exit with its status. After a worker process was killed, the standard library's process
    pool can leave a thread that blocks the interpreter's shutdown; a daemon timer ends the
    process with the same status if shutdown takes longer than :data:`EXIT_GRACE_SECONDS`, so
    the command never hangs after it has said what happened."""
    import threading

    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    watchdog = threading.Timer(EXIT_GRACE_SECONDS, _force_exit, (code,))
    watchdog.daemon = True
    watchdog.start()
    sys.exit(code)


if __name__ == "__main__":
    entry()
