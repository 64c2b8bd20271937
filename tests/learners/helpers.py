"""Small environments, instincts and learners for the learner tests (no evorl_deap.envs)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class ChainEnv(gym.Env):
    """Observation ``[t]``; step ``t`` pays ``rewards[t]``; ends after ``len(rewards)`` steps.

    ``info["rewardless"]`` is True when the state reached (``t + 1``) is in ``rewardless``;
    there the reward is 0.0 and ``info["true_reward"]`` keeps the real one.
    """

    def __init__(self, rewards, rewardless=(), terminate=True):
        self.rewards = list(rewards)
        self.rewardless = set(rewardless)
        self.terminate = terminate
        self.observation_space = spaces.Box(0.0, float(len(self.rewards)), (1,), np.float64)
        self.action_space = spaces.Discrete(2)
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.array([0.0]), {}

    def step(self, action):
        r = float(self.rewards[self.t])
        self.t += 1
        done = self.t >= len(self.rewards)
        info = {"true_reward": r}
        if self.t in self.rewardless:
            info["rewardless"] = True
            r = 0.0
        obs = np.array([float(self.t)])
        return obs, r, done and self.terminate, done and not self.terminate, info


class RewardlessCells(gym.Wrapper):
    """Reward 0.0 and ``info["rewardless"] = True`` where the reached cell is marked."""

    def __init__(self, env, binning, fraction, seed=0):
        super().__init__(env)
        self.binning = binning
        n = binning.n_bins
        marked = np.random.default_rng(seed).permutation(n)[: int(round(fraction * n))]
        self.mask = np.zeros(n, dtype=bool)
        self.mask[marked] = True

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        info = dict(info)
        info["true_reward"] = float(r)
        if self.mask[self.binning.index(obs)]:
            info["rewardless"] = True
            r = 0.0
        return obs, r, term, trunc, info


class StepsInstinct:
    """Claims action ``action`` when ``obs[0]`` is one of ``steps``; silent elsewhere."""

    def __init__(self, steps, action=1):
        self.steps = {float(s) for s in steps}
        self.action = action

    def __call__(self, obs):
        return self.action if float(obs[0]) in self.steps else None

    def batch(self, obs2d):
        claimed = np.isin(np.asarray(obs2d)[:, 0], list(self.steps))
        return np.full(len(claimed), self.action, dtype=np.int64), claimed


class AngleInstinct:
    """CartPole: pushes right when the pole angle exceeds ``limit`` (claims that region)."""

    def __init__(self, limit=0.05):
        self.limit = limit

    def __call__(self, obs):
        return 1 if obs[2] > self.limit else None

    def batch(self, obs2d):
        claimed = np.asarray(obs2d)[:, 2] > self.limit
        return np.ones(len(claimed), dtype=np.int64), claimed


class RecordingLearner:
    """Records every act/observe call; acts ``0``."""

    class config:  # noqa: N801 - mimics a config object's attribute
        gamma = 0.5

    def __init__(self):
        self.acted = []
        self.observed = []
        self.episodes = 0
        self.finished = 0

    def act(self, obs, explore=True):
        self.acted.append(float(obs[0]))
        return 0

    def act_batch(self, obs2d):
        return np.zeros(len(obs2d), dtype=np.int64)

    def observe(self, obs, action, reward, next_obs, discount, terminated, feedback=True):
        self.observed.append(
            (float(obs[0]), action, reward, float(next_obs[0]), discount, terminated, feedback)
        )

    def end_episode(self):
        self.episodes += 1

    def finish(self):
        self.finished += 1

    def get_state(self):
        return {"age": np.array(float(self.episodes))}

    def set_state(self, state):
        self.episodes = int(state["age"])


def mlp_outputs(state, prefix: str, obs: np.ndarray, activation) -> np.ndarray:
    """A reference forward pass in float64 numpy of the MLP ``prefix.0``, ``prefix.2``, ...
    of a learned state (``activation`` between the layers)."""
    x = np.asarray(obs, dtype=np.float64)
    j = 0
    while f"{prefix}.{j + 2}.weight" in state:
        x = activation(x @ np.asarray(state[f"{prefix}.{j}.weight"], np.float64).T
                       + state[f"{prefix}.{j}.bias"])
        j += 2
    return x @ np.asarray(state[f"{prefix}.{j}.weight"], np.float64).T + state[f"{prefix}.{j}.bias"]
