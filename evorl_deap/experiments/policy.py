"""Load a run folder's best agent back into a policy a user can call or roll out.

The agent is read from plain files only: the tree from ``best_tree.txt`` (parsed with the
run's primitive set) and the learned state from ``best_learned.npz`` (no pickle). The policy
asks the instinct first and the greedy learner where the instinct is silent, as at maturity.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from deap import gp

from evorl_deap.bt import compile_bt, parse_bt
from evorl_deap.envs import make_env
from evorl_deap.evolution import PRESETS, make_toolbox
from evorl_deap.evolution.baselines import SilentInstinct
from evorl_deap.evolution.toolbox import resolve_learner
from evorl_deap.experiments import folder as fs
from evorl_deap.experiments.spec import RunConfig
from evorl_deap.learners import check_state, load_state

__all__ = ["MIN_VIDEO_WIDTH", "Policy", "decision_grid", "load_policy", "read_tree", "run_pset"]

#: The narrowest film :meth:`Policy.record_video` makes, in pixels.
MIN_VIDEO_WIDTH = 16


def run_pset(config: RunConfig) -> gp.PrimitiveSetTyped:
    """The primitive set a run's trees were built from."""
    learner = None if config.family == "ea" else config.learner
    kwargs = config.toolbox_kwargs
    if learner is None:
        kwargs.pop("learner_kwargs")
    toolbox = make_toolbox(config.env_id, learner=learner, preset=config.preset, workers=1,
                           **kwargs)
    toolbox.close()
    return toolbox.pset


def read_tree(text: str, pset: gp.PrimitiveSetTyped) -> gp.PrimitiveTree:
    """A tree from its canonical text (``str(tree)``), checked against ``pset``.

    Every tree this package reads back from a file goes through this one function.
    """
    return parse_bt(text, pset)


class Policy:
    """A run's best agent: ``policy(obs) -> action``, and ``predict`` as Stable-Baselines3's.

    :ivar config: the run's :class:`RunConfig`.
    :ivar tree: the instinct's text (``None`` for RL-only).
    :ivar instinct: the compiled instinct (never claims a state for RL-only).
    :ivar learner: the live greedy learner, or ``None`` for EA-only.
    :ivar learned: the learned state the learner was built from (``None`` without one).
    :ivar cannot_act: ``None``, or why the agent cannot act: its run has a learner but no
        learned state (an exported run's folder). Its instinct can still be drawn; acting
        (:meth:`predict`, :meth:`decide`, :meth:`rollout`, :meth:`record_video`) raises
        ``ValueError`` with this text.
    :ivar observation_space: the environment's observation space.
    :ivar action_space: the environment's action space.
    """

    def __init__(self, config: RunConfig, tree: str | None, learned: dict | None, *,
                 folder: Path | None = None, pset: gp.PrimitiveSetTyped | None = None,
                 learner=None):
        self.config = config
        self.tree = tree
        self.learned = learned
        self.default_action = 0
        if tree is not None:
            pset = run_pset(config) if pset is None else pset
            self.pset = pset
            try:
                parsed = read_tree(tree, pset)
            except ValueError as exc:
                if folder is None:
                    raise
                raise ValueError(f"{folder / fs.TREE}: {exc}") from None
            self.instinct = compile_bt(parsed, pset)
            self.default_action = pset.bt_spec.default_action
        else:
            self.pset = None
            self.instinct = SilentInstinct()
        self.learner = None
        #: Why the agent cannot act (a run with a learner but no learned state, as an exported
        #: run keeps it), or ``None``; its instinct can still be read and drawn.
        self.cannot_act = None
        if config.learner is not None and learned is None:
            where = "this agent" if folder is None else str(folder)
            self.cannot_act = (f"{where} has a {config.learner} learner but no learned state "
                               f"({fs.LEARNED}), so it cannot act; an exported run keeps only "
                               f"what the tables need: roll out the run's own folder")
        env = make_env(config.env_id, bins=config.bins, **config.env_kwargs)
        try:
            self.observation_space = env.observation_space
            self.action_space = env.action_space
            if config.learner is not None and learned is not None:
                cfg = learner if learner is not None else resolve_learner(
                    config.learner, PRESETS[config.preset].exploration, config.learner_kwargs)
                self.learner = cfg.build(env.observation_space, env.action_space, seed=0,
                                         binning=env.binning, env_id=config.env_id)
                where = "learned state" if folder is None else f"learned-state file " \
                    f"{folder / fs.LEARNED}"
                check_state(learned, self.learner.get_state(), where)
                self.learner.set_state(learned)
        finally:
            env.close()

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Actions for one observation or a batch, in Stable-Baselines3's shape.

        The instinct decides where it claims the state, the learner elsewhere (greedy if
        ``deterministic``, else exploring as in infancy); EA-only agents take the default
        action there. ``state`` and ``episode_start`` exist for SB3's signature: the agent has
        no recurrent state, so ``state`` is returned as given.

        :param observation: one observation of :attr:`observation_space`, or a batch of them
            (one more leading axis).
        :returns: ``(actions, state)``: an int64 array of shape ``()`` for one observation,
            ``(n,)`` for a batch of ``n``.
        """
        self._check_can_act()
        obs = np.asarray(observation)
        single_ndim = max(len(self.observation_space.shape or ()), 0)
        if obs.ndim not in (single_ndim, single_ndim + 1):
            raise ValueError(
                f"observation must have shape {self.observation_space.shape} or (n, "
                f"*{self.observation_space.shape}); got {obs.shape}"
            )
        batch = obs.reshape((1, *obs.shape)) if obs.ndim == single_ndim else obs
        actions = np.empty(len(batch), dtype=np.int64)
        for i, row in enumerate(batch):
            claim = self.instinct(row)
            if claim is not None:
                actions[i] = int(claim)
            elif self.learner is None:
                actions[i] = self.default_action
            else:
                actions[i] = int(self.learner.act(row, explore=not deterministic))
        return (actions.reshape(()) if obs.ndim == single_ndim else actions), state

    def decide(self, obs: Any) -> tuple[int, bool]:
        """``(action, by_instinct)`` for one observation."""
        self._check_can_act()
        claim = self.instinct(obs)
        if claim is not None:
            return int(claim), True
        if self.learner is None:
            return self.default_action, False
        return int(self.learner.act(obs, explore=False)), False

    def _check_can_act(self) -> None:
        if self.cannot_act is not None:
            raise ValueError(self.cannot_act)

    def __call__(self, obs: Any) -> int:
        return self.decide(obs)[0]

    def rollout(self, episodes: int = 1, seed: int | None = 0, render_mode: str | None = None,
                max_frames: int = 1000) -> dict[str, Any]:
        """Play ``episodes`` episodes of the true-reward environment.

        :param render_mode: ``None``, ``"human"`` (a window) or ``"rgb_array"`` (frames are
            returned, at most ``max_frames``).
        :returns: ``{"returns": [...], "instinct_ratio": float, "frames": [...]}``.
        """
        self._check_can_act()
        if int(episodes) != episodes or episodes < 1:
            raise ValueError(f"episodes must be an integer >= 1; got {episodes!r}")
        if render_mode not in (None, "human", "rgb_array"):
            raise ValueError(f"render_mode must be None, 'human' or 'rgb_array'; got "
                             f"{render_mode!r}")
        kwargs = {} if render_mode is None else {"render_mode": render_mode}
        env = make_env(self.config.env_id, bins=self.config.bins, **self.config.env_kwargs,
                       **kwargs)
        frames: list = []
        try:
            result = self._play(env, int(episodes), seed,
                                frames if render_mode == "rgb_array" else None, max_frames)
        finally:
            env.close()
        return {**result, "frames": frames}

    def record_video(self, path: str | Path, episodes: int = 1, seed: int | None = 0,
                     width: int | None = None) -> dict:
        """Film ``episodes`` episodes of the true-reward environment into ``path``.

        Recorded through gymnasium's ``RecordVideo`` (needs the ``video`` extra: moviepy);
        ``.mp4`` is written as recorded, ``.gif`` converted from it.

        :param width: the film's width in pixels (``None``: the env's render size), its
            height scaled to match; both are rounded to even pixels, as video codecs need.
            A smaller film is a smaller file, e.g. a GIF for a web page.
        :returns: the roll-out's ``{"returns": [...], "instinct_ratio": float, "path": str}``.
        """
        self._check_can_act()
        import shutil
        import tempfile

        from gymnasium.wrappers import RecordVideo

        path = Path(path)
        if path.suffix.lower() not in (".mp4", ".gif"):
            raise ValueError(f"video path must end in .mp4 or .gif; got {str(path)!r}")
        if int(episodes) != episodes or episodes < 1:
            raise ValueError(f"episodes must be an integer >= 1; got {episodes!r}")
        if width is not None and (isinstance(width, bool) or int(width) != width
                                  or width < MIN_VIDEO_WIDTH):
            raise ValueError(f"width must be an integer >= {MIN_VIDEO_WIDTH} or None; got "
                             f"{width!r}")
        try:
            import moviepy  # noqa: F401  (RecordVideo's writer)
        except ImportError as exc:
            raise ImportError("a video needs moviepy: pip install 'evorl-deap[video]'") from exc
        with tempfile.TemporaryDirectory() as tmp:
            frames = Path(tmp) / "episodes"
            env = RecordVideo(make_env(self.config.env_id, render_mode="rgb_array"), frames,
                              episode_trigger=lambda _: True, name_prefix="episode",
                              disable_logger=True)
            try:
                result = self._play(env, int(episodes), seed)
            finally:
                env.close()
            clips = sorted(frames.glob("episode-episode-*.mp4"),
                           key=lambda f: int(f.stem.rsplit("-", 1)[1]))
            path.parent.mkdir(parents=True, exist_ok=True)
            if len(clips) == 1 and path.suffix.lower() == ".mp4" and width is None:
                shutil.move(str(clips[0]), path)
            else:
                from moviepy import VideoFileClip, concatenate_videoclips

                parts = [VideoFileClip(str(c)) for c in clips]
                video = concatenate_videoclips(parts)
                if width is not None:
                    w, h = video.size
                    video = video.resized(new_size=(_even(width), _even(width * h / w)))
                try:
                    if path.suffix.lower() == ".gif":
                        video.write_gif(str(path), logger=None)
                    else:
                        video.write_videofile(str(path), logger=None)
                finally:
                    for part in parts:
                        part.close()
        return {**result, "path": str(path)}

    def _play(self, env, episodes: int, seed: int | None, frames: list | None = None,
              max_frames: int = 0) -> dict:
        """Play ``episodes`` episodes of ``env`` (episode ``k`` reset with ``seed + k``);
        append up to ``max_frames`` rendered frames to ``frames`` if it is given."""
        returns = []
        steps = by_instinct = 0
        for ep in range(episodes):
            obs, _ = env.reset(seed=None if seed is None else seed + ep)
            total, done = 0.0, False
            while not done:
                action, claimed = self.decide(obs)
                obs, reward, terminated, truncated, _ = env.step(action)
                total += float(reward)
                steps += 1
                by_instinct += claimed
                done = terminated or truncated
                if frames is not None and len(frames) < max_frames:
                    frames.append(env.render())
            returns.append(total)
        return {"returns": returns, "instinct_ratio": by_instinct / max(steps, 1)}


def _even(pixels: float) -> int:
    """``pixels`` rounded to the nearest even count (at least 2)."""
    return max(2, 2 * round(pixels / 2))


def load_policy(folder: str | Path) -> Policy:
    """The best agent of a finished run folder.

    Both files are read as data only: the tree with :func:`~evorl_deap.bt.parse_bt`, the
    learned state with :func:`~evorl_deap.learners.load_state` and checked against the
    learner it is loaded into.

    :raises FolderError: if the folder holds no finished run.
    :raises ValueError: naming the file, if the tree or the learned state is not valid.
    """
    folder = Path(folder)
    config = fs.read_config(folder)
    fs.read_summary(folder)
    tree_file = folder / fs.TREE
    tree = None
    if tree_file.exists():
        try:
            tree = tree_file.read_text(encoding="utf-8").strip()
        except (OSError, UnicodeDecodeError) as exc:
            raise fs.FolderError(f"cannot read {tree_file}: {exc}") from None
    learned_file = folder / fs.LEARNED
    learned = load_state(learned_file) if learned_file.exists() else None
    return Policy(config, tree, learned, folder=folder)


def decision_grid(policy: Policy, dims: tuple[int, int], edges: tuple[np.ndarray, np.ndarray],
                  fill: np.ndarray, resolution: int = 60) -> tuple[np.ndarray, ...]:
    """The instinct's decision over a 2-D slice of the state space.

    :param dims: the two observation dimensions that vary.
    :param edges: ``(x_range, y_range)`` as ``(low, high)`` pairs.
    :param fill: the observation the other dimensions are held at.
    :returns: ``(xs, ys, decision)`` where ``decision[j, i]`` is the action the instinct claims
        at ``(xs[i], ys[j])``, or -1 where the learner decides.
    """
    xs = np.linspace(edges[0][0], edges[0][1], resolution)
    ys = np.linspace(edges[1][0], edges[1][1], resolution)
    gx, gy = np.meshgrid(xs, ys)
    obs = np.tile(np.asarray(fill, dtype=np.float32), (gx.size, 1))
    obs[:, dims[0]] = gx.ravel()
    obs[:, dims[1]] = gy.ravel()
    actions, claimed = policy.instinct.batch(obs)
    decision = np.where(claimed, actions, -1).reshape(gy.shape)
    return xs, ys, decision
