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

from evorl_deap.bt import compile_bt
from evorl_deap.envs import make_env
from evorl_deap.evolution import PRESETS, make_toolbox
from evorl_deap.evolution.baselines import SilentInstinct
from evorl_deap.evolution.toolbox import resolve_learner
from evorl_deap.experiments import folder as fs
from evorl_deap.experiments.spec import RunConfig
from evorl_deap.learners import load_state

__all__ = ["Policy", "decision_grid", "load_policy", "run_pset"]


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


class Policy:
    """A run's best agent: ``policy(obs) -> action``.

    :ivar config: the run's :class:`RunConfig`.
    :ivar tree: the instinct's text (``None`` for RL-only).
    :ivar instinct: the compiled instinct (never claims a state for RL-only).
    :ivar learner: the live greedy learner, or ``None`` for EA-only.
    """

    def __init__(self, config: RunConfig, tree: str | None, learned: dict | None):
        self.config = config
        self.tree = tree
        self.default_action = 0
        if tree is not None:
            pset = run_pset(config)
            self.pset = pset
            self.instinct = compile_bt(gp.PrimitiveTree.from_string(tree, pset), pset)
            self.default_action = pset.bt_spec.default_action
        else:
            self.pset = None
            self.instinct = SilentInstinct()
        self.learner = None
        if config.learner is not None and learned is not None:
            cfg = resolve_learner(config.learner, PRESETS[config.preset].exploration,
                                  config.learner_kwargs)
            env = make_env(config.env_id, bins=config.bins, **config.env_kwargs)
            try:
                self.learner = cfg.build(env.observation_space, env.action_space, seed=0,
                                         binning=env.binning, env_id=config.env_id)
            finally:
                env.close()
            self.learner.set_state(learned)

    def decide(self, obs: Any) -> tuple[int, bool]:
        """``(action, by_instinct)`` for one observation."""
        claim = self.instinct(obs)
        if claim is not None:
            return int(claim), True
        if self.learner is None:
            return self.default_action, False
        return int(self.learner.act(obs, explore=False)), False

    def __call__(self, obs: Any) -> int:
        return self.decide(obs)[0]

    def rollout(self, episodes: int = 1, seed: int | None = 0, render_mode: str | None = None,
                max_frames: int = 1000) -> dict[str, Any]:
        """Play ``episodes`` episodes of the true-reward environment.

        :param render_mode: ``None``, ``"human"`` (a window) or ``"rgb_array"`` (frames are
            returned, at most ``max_frames``).
        :returns: ``{"returns": [...], "instinct_ratio": float, "frames": [...]}``.
        """
        if int(episodes) != episodes or episodes < 1:
            raise ValueError(f"episodes must be an integer >= 1; got {episodes!r}")
        if render_mode not in (None, "human", "rgb_array"):
            raise ValueError(f"render_mode must be None, 'human' or 'rgb_array'; got "
                             f"{render_mode!r}")
        kwargs = {} if render_mode is None else {"render_mode": render_mode}
        env = make_env(self.config.env_id, bins=self.config.bins, **self.config.env_kwargs,
                       **kwargs)
        returns, frames = [], []
        steps = by_instinct = 0
        try:
            for ep in range(int(episodes)):
                obs, _ = env.reset(seed=None if seed is None else seed + ep)
                total, done = 0.0, False
                while not done:
                    action, claimed = self.decide(obs)
                    obs, reward, terminated, truncated, _ = env.step(action)
                    total += float(reward)
                    steps += 1
                    by_instinct += claimed
                    done = terminated or truncated
                    if render_mode == "rgb_array" and len(frames) < max_frames:
                        frames.append(env.render())
                returns.append(total)
        finally:
            env.close()
        return {"returns": returns, "instinct_ratio": by_instinct / max(steps, 1),
                "frames": frames}


def load_policy(folder: str | Path) -> Policy:
    """The best agent of a finished run folder.

    :raises FolderError: if the folder holds no finished run.
    """
    folder = Path(folder)
    config = fs.read_config(folder)
    fs.read_summary(folder)
    tree_file = folder / fs.TREE
    tree = tree_file.read_text().strip() if tree_file.exists() else None
    learned_file = folder / fs.LEARNED
    learned = load_state(learned_file) if learned_file.exists() else None
    return Policy(config, tree, learned)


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
