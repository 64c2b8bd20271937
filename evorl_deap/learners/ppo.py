"""Proximal Policy Optimization: separate actor and critic MLPs, GAE, clipped objective.

Transitions are collected until ``n_steps`` are stored, then the networks train for
``n_epochs`` over shuffled minibatches; :meth:`PPOAgent.finish` trains on whatever remains at
the end of an infancy. Each semi-MDP transition keeps its discount ``d = gamma**k``:
``delta = r + d * V(s') - V(s)`` (no ``V(s')`` after a termination) and
``A_t = delta_t + d_t * gae_lambda * A_{t+1}`` along an unbroken chain of transitions, so
lambda weighs per decision of the learner, not per env step. A chain breaks at an episode's
end and where a transition without feedback was skipped. Old log-probabilities and values are
recomputed at the start of an update: the policy does not change while a rollout is collected.

The lineage age can drive the entropy bonus (``entropy_schedule="age"``: from
``ent_coef_start`` to ``ent_coef_end`` over ``ent_decay_episodes``); by default the entropy
coefficient is the constant ``ent_coef`` (the rl-zoo CartPole value 0.0) and the age is only
carried along.

In Evo-RL an infancy is 10 episodes, about 100 to 2,000 learner transitions. A rollout of
``n_steps`` fits several times into a long infancy, and a short one still trains: the final
partial rollout is used by :meth:`PPOAgent.finish` (minibatches are at most the rollout), so
every infancy with two or more stored transitions takes at least ``n_epochs`` gradient steps.
The learned state is both networks' weights and the age, and with ``inherit_optimizer`` Adam's
moments and step count (averaged by the mate like the weights; never perturbed). PPO is
on-policy, so no transitions are inherited. ``docs/rl-settings.rst`` gives each setting's
reason and measurements.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from evorl_deap.envs.binning import Binning
from evorl_deap.learners._torch import (
    ActsThroughViews,
    ObsEncoder,
    forward_np,
    load_net,
    make_mlp,
    net_shapes,
    net_state,
    numpy_views,
    torch_generator,
)
from evorl_deap.learners.base import (
    SCHEDULES,
    NetStateMerging,
    adam_state_arrays,
    check_bool,
    check_choice,
    check_common,
    check_int,
    check_positive,
    check_unit,
    discrete_actions,
    load_adam_state,
    split_optional,
)
from evorl_deap.learners.dqn import _check_hidden
from evorl_deap.learners.schedule import scheduled_value

__all__ = ["PPOAgent", "PPOLearner"]


@dataclass(frozen=True)
class PPOLearner(NetStateMerging):
    """Configuration of a PPO learner (build a live one with :meth:`build`).

    The defaults are the rl-zoo CartPole-v1 settings except the rollout: 128 transitions,
    minibatches of 64 and 10 epochs (the zoo: 8 envs x 32 steps = 256, one minibatch, 20
    epochs), so that an infancy holds several updates (see the module docstring). The zoo's
    settings are ``PPOLearner(n_steps=256, batch_size=256, n_epochs=20)``, and its linear decay
    of the learning rate and clip range over 1e5 steps ``anneal_steps=100_000``.
    :attr:`PPOAgent.grad_steps` counts a live learner's gradient steps.
    """

    WEIGHT_PREFIXES = ("actor.", "critic.")
    #: PPO learns on-policy: no transitions are inherited.
    inherited_replay = 0

    #: Discount per environment step.
    gamma: float = 0.98
    #: GAE lambda (per learner decision).
    gae_lambda: float = 0.8
    #: Adam step size (initial value if annealed).
    learning_rate: float = 1e-3
    #: Hidden layer sizes of both actor and critic (tanh).
    hidden: tuple[int, ...] = (64, 64)
    #: Transitions per rollout (an update runs when this many are stored).
    n_steps: int = 128
    #: Minibatch size (at most the rollout).
    batch_size: int = 64
    #: Passes over each rollout.
    n_epochs: int = 10
    #: PPO clip range (initial value if annealed).
    clip_range: float = 0.2
    #: Weight of the value loss.
    vf_coef: float = 0.5
    #: Gradient-norm clip.
    max_grad_norm: float = 0.5
    #: Normalise advantages per minibatch.
    normalize_advantage: bool = True
    #: If set, learning rate and clip range decay linearly to 0 over this many transitions of
    #: the learner's own (SB3's ``linear`` schedules); ``None``: constant.
    anneal_steps: int | None = None
    #: ``"constant"``: entropy coefficient ``ent_coef``; ``"age"``: decays with lineage age.
    entropy_schedule: str = "constant"
    #: Entropy coefficient of the ``"constant"`` schedule.
    ent_coef: float = 0.0
    #: Entropy coefficient at age 0 under ``"age"``.
    ent_coef_start: float = 0.01
    #: Entropy coefficient from age ``ent_decay_episodes`` on under ``"age"``.
    ent_coef_end: float = 0.0
    #: Episodes of lineage age over which the entropy coefficient decays.
    ent_decay_episodes: float = 300.0
    #: ``"skip"``: transitions without feedback are not stored; ``"zero"``: stored with reward 0.
    rewardless: str = "skip"
    #: ``"auto"``: one-hot for a Discrete observation space, flattened for a Box;
    #: ``"one_hot"`` requires a Discrete space, ``"none"`` a Box.
    obs_encoding: str = "auto"
    #: Default standard deviation of :meth:`perturb`'s noise on the weights.
    perturb_sigma: float = 0.02
    #: torch intra-op threads, set at build (two workers on two cores must not fight).
    num_threads: int = 1
    #: Inherit Adam's first and second moments and step count (else a fresh optimizer).
    inherit_optimizer: bool = False

    def __post_init__(self) -> None:
        check_common(self)
        check_unit("gae_lambda", self.gae_lambda)
        check_positive("learning_rate", self.learning_rate)
        check_positive("clip_range", self.clip_range)
        check_positive("vf_coef", self.vf_coef, allow_zero=True)
        check_positive("max_grad_norm", self.max_grad_norm)
        check_choice("entropy_schedule", self.entropy_schedule, SCHEDULES)
        for name in ("ent_coef", "ent_coef_start", "ent_coef_end", "ent_decay_episodes"):
            check_positive(name, getattr(self, name), allow_zero=True)
        for name in ("n_steps", "batch_size", "n_epochs"):
            check_int(name, getattr(self, name), 1)
        if self.anneal_steps is not None and (
            not isinstance(self.anneal_steps, int) or self.anneal_steps < 1
        ):
            raise ValueError(f"anneal_steps must be None or an int >= 1; got {self.anneal_steps!r}")
        check_bool("inherit_optimizer", self.inherit_optimizer)
        _check_hidden(self.hidden)

    def build(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        *,
        seed: int | None = None,
        binning: Binning | None = None,
        env_id: str | None = None,
    ) -> PPOAgent:
        """A live learner for these spaces (``binning`` and ``env_id`` are accepted and unused).

        :param seed: seeds the learner's numpy and torch generators.
        """
        n_actions = discrete_actions(action_space, "PPOLearner")
        encoder = ObsEncoder(observation_space, self.obs_encoding, "PPOLearner")
        return PPOAgent(self, encoder, n_actions, seed)


class PPOAgent(ActsThroughViews):
    """A live PPO learner; see :class:`PPOLearner` for the settings."""

    ACTING_NET = "actor"

    def __init__(self, config: PPOLearner, encoder: ObsEncoder, n_actions: int, seed):
        torch.set_num_threads(config.num_threads)
        self.config = config
        self.encoder = encoder
        self.n_actions = n_actions
        self._rng = np.random.default_rng(seed)
        gen = torch_generator(seed, self._rng)
        dim = encoder.dim
        self.actor = make_mlp(dim, config.hidden, n_actions, "tanh", gen, 0.01)
        self.critic = make_mlp(dim, config.hidden, 1, "tanh", gen, 1.0)
        self._params = list(self.actor.parameters()) + list(self.critic.parameters())
        self.optimizer = torch.optim.Adam(self._params, lr=config.learning_rate, eps=1e-5)
        self._views = numpy_views(self.actor)
        self._buf: list[tuple] = []
        self._breaks: list[bool] = []
        self._steps = 0
        self._age = 0.0
        self.updates = 0
        #: Gradient (minibatch) steps taken since this learner was built.
        self.grad_steps = 0

    @property
    def age(self) -> float:
        """Lineage age: infancy episodes trained by this state's ancestors and itself."""
        return self._age

    @property
    def transitions(self) -> int:
        """Transitions observed since this learner was built (skipped ones included)."""
        return self._steps

    @property
    def ent_coef(self) -> float:
        """The entropy coefficient at the current age."""
        c = self.config
        return scheduled_value(
            c.entropy_schedule, c.ent_coef, self._age, c.ent_coef_start, c.ent_coef_end,
            c.ent_decay_episodes,
        )

    def act(self, obs, explore: bool = True) -> int:
        logits = forward_np(self._views, self.encoder.encode(obs), False)
        if not explore:
            return int(logits.argmax())
        p = np.exp(logits - logits.max())
        cum = np.cumsum(p)
        a = int(np.searchsorted(cum, self._rng.random() * cum[-1], side="right"))
        return min(a, self.n_actions - 1)

    def act_batch(self, obs2d: np.ndarray) -> np.ndarray:
        x = self.encoder.encode_batch(obs2d)
        return forward_np(self._views, x, False).argmax(axis=1).astype(np.int64)

    def observe(self, obs, action, reward, next_obs, discount, terminated, feedback=True) -> None:
        self._steps += 1
        if not feedback and self.config.rewardless == "skip":
            if self._breaks:
                self._breaks[-1] = True
            return
        enc = self.encoder.encode
        self._buf.append(
            (enc(obs), int(action), float(reward), enc(next_obs), float(discount), bool(terminated))
        )
        self._breaks.append(bool(terminated))
        if len(self._buf) >= self.config.n_steps:
            self._update()

    def end_episode(self) -> None:
        if self._breaks:
            self._breaks[-1] = True
        self._age += 1.0

    def finish(self) -> None:
        """Train on the transitions collected since the last update."""
        if len(self._buf) >= 2:
            self._update()
        self._buf.clear()
        self._breaks.clear()

    def _update(self) -> None:
        c = self.config
        obs = torch.from_numpy(np.stack([t[0] for t in self._buf]))
        act = torch.tensor([t[1] for t in self._buf], dtype=torch.int64)
        rew = np.array([t[2] for t in self._buf], dtype=np.float32)
        nxt = torch.from_numpy(np.stack([t[3] for t in self._buf]))
        disc = np.array([t[4] for t in self._buf], dtype=np.float32)
        term = np.array([t[5] for t in self._buf], dtype=np.float32)
        brk = np.array(self._breaks, dtype=np.float32)
        brk[-1] = 1.0
        self._buf.clear()
        self._breaks.clear()
        n = len(rew)
        with torch.no_grad():
            values = self.critic(obs).squeeze(1).numpy()
            next_values = self.critic(nxt).squeeze(1).numpy()
            old_logp = torch.log_softmax(self.actor(obs), dim=1).gather(1, act[:, None])[:, 0]
        delta = rew + disc * (1.0 - term) * next_values - values
        link = disc * c.gae_lambda * (1.0 - brk)
        adv = np.zeros(n, dtype=np.float32)
        running = 0.0
        for t in range(n - 1, -1, -1):
            running = delta[t] + link[t] * running
            adv[t] = running
        returns = torch.from_numpy(adv + values)
        adv_t = torch.from_numpy(adv)
        if c.anneal_steps is not None:
            frac = max(1.0 - self._steps / c.anneal_steps, 0.0)
        else:
            frac = 1.0
        lr, clip = c.learning_rate * frac, c.clip_range * frac
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        ent_coef = self.ent_coef
        bs = min(c.batch_size, n)
        for _ in range(c.n_epochs):
            perm = torch.from_numpy(self._rng.permutation(n))
            for start in range(0, n, bs):
                mb = perm[start:start + bs]
                logp_all = torch.log_softmax(self.actor(obs[mb]), dim=1)
                logp = logp_all.gather(1, act[mb][:, None])[:, 0]
                a = adv_t[mb]
                if c.normalize_advantage and len(mb) > 1:
                    a = (a - a.mean()) / (a.std() + 1e-8)
                ratio = torch.exp(logp - old_logp[mb])
                pg = -torch.min(ratio * a, torch.clamp(ratio, 1 - clip, 1 + clip) * a).mean()
                v_loss = nn.functional.mse_loss(self.critic(obs[mb]).squeeze(1), returns[mb])
                loss = pg + c.vf_coef * v_loss
                if ent_coef:
                    entropy = -(logp_all.exp() * logp_all).sum(dim=1).mean()
                    loss = loss - ent_coef * entropy
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(self._params, c.max_grad_norm)
                self.optimizer.step()
                self.grad_steps += 1
        self.updates += 1

    def get_state(self) -> dict[str, np.ndarray]:
        state = net_state("actor", self.actor)
        state.update(net_state("critic", self.critic))
        state["age"] = np.array(self._age, dtype=np.float64)
        if self.config.inherit_optimizer:
            state.update(adam_state_arrays(self.optimizer, "actor", self.actor))
            state.update(adam_state_arrays(self.optimizer, "critic", self.critic))
        return state

    def set_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Load a learned state. The weights and age are required; Adam's moments, if this
        config inherits them, may be absent (a state of weights only: a fresh optimizer)."""
        expected = net_shapes("actor", self.actor)
        expected.update(net_shapes("critic", self.critic))
        expected["age"] = ()
        optional = {}
        if self.config.inherit_optimizer:
            optional["adam"] = {f"adam_{mv}.{k}": s for k, s in expected.items() if k != "age"
                                for mv in ("m", "v")} | {"adam_step": ()}
        checked = split_optional(state, expected, optional)
        load_net("actor", self.actor, checked)
        load_net("critic", self.critic, checked)
        load_adam_state(self.optimizer, "actor", self.actor, checked)
        load_adam_state(self.optimizer, "critic", self.critic, checked)
        self._age = float(checked["age"])
