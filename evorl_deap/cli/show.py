"""``evorl-deap show``: a run's configuration, summary and best instinct; with
``--episodes``, ``--render`` or ``--video``, its best agent rolled out."""

from __future__ import annotations

import json
from pathlib import Path

from evorl_deap.cli.options import UsageError, check_paths
from evorl_deap.cli.output import print_rollout, print_summary, printable

__all__ = ["add_parser", "command"]


def add_parser(sub) -> None:
    """Add ``show`` and its options to the subcommands ``sub``."""
    show = sub.add_parser("show", help="a run's summary and best instinct")
    show.add_argument("run", metavar="RUN", help="a run folder")
    show.add_argument("--episodes", type=int, default=0,
                      help="roll the best agent out for this many episodes")
    show.add_argument("--render", action="store_true", help="render the roll-out in a window")
    show.add_argument("--video", default=None, metavar="FILE",
                      help="film the roll-out (--episodes, default 1) into FILE.mp4 or "
                      "FILE.gif (needs the video extra)")
    show.add_argument("--video-width", type=int, default=None, metavar="PX",
                      help="the film's width in pixels (default: the env's render size)")


def command(args) -> int:
    """Print the run, then roll it out or film it as asked; 0."""
    from evorl_deap.experiments import folder as fs
    from evorl_deap.experiments.policy import MIN_VIDEO_WIDTH, load_policy

    check_paths(args)
    if args.episodes < 0:
        raise UsageError(f"--episodes must be >= 0; got {args.episodes}")
    if args.video is not None and Path(args.video).suffix.lower() not in (".mp4", ".gif"):
        raise UsageError(f"--video must name a .mp4 or .gif file; got {args.video!r}")
    if args.video_width is not None and args.video is None:
        raise UsageError("--video-width needs --video FILE")
    if args.video_width is not None and args.video_width < MIN_VIDEO_WIDTH:
        raise UsageError(f"--video-width must be >= {MIN_VIDEO_WIDTH} pixels; got "
                         f"{args.video_width}")
    folder = Path(args.run)
    config = fs.read_config(folder)
    summary = fs.read_summary(folder)
    print(f"run {folder}: {config.env_id}, method {config.method}, "
          f"{config.rewardless:.0%} rewardless, seed {config.seed}, preset {config.preset}")
    settings = {k: v for k, v in config.toolbox_kwargs.items() if v}
    if settings:
        print("settings: " + ", ".join(f"{k} {json.dumps(v)}" for k, v in settings.items()))
    print_summary(summary)
    render = folder / fs.TREE_RENDER
    if render.exists():
        print(printable(render.read_text(encoding="utf-8", errors="replace")).rstrip())
    if args.video is not None:
        result = load_policy(folder).record_video(args.video, max(args.episodes, 1),
                                                  width=args.video_width)
        print_rollout(result)
        print(f"video: {result['path']}")
    elif args.episodes:
        policy = load_policy(folder)
        print_rollout(policy.rollout(args.episodes,
                                     render_mode="human" if args.render else None))
    return 0
