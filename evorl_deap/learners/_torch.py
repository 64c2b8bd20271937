"""Small torch helpers shared by the neural learners (DQN, PPO).

Acting uses a numpy forward pass over views of the parameters (``param.detach().numpy()``
shares memory with the tensor, and the optimizer updates in place), which costs a few
microseconds per observation instead of torch's per-call overhead.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from evorl_deap.learners.base import resolve_obs_encoding


class ObsEncoder:
    """Turns observations of a space into float32 vectors: flatten a Box, one-hot a Discrete
    (the encoding resolved by :func:`~evorl_deap.learners.base.resolve_obs_encoding`)."""

    def __init__(self, observation_space: spaces.Space, encoding: str, learner: str):
        self.one_hot = resolve_obs_encoding(observation_space, encoding, learner) == "one_hot"
        if self.one_hot:
            self.start = int(observation_space.start)
            self.dim = int(observation_space.n)
            self._eye = np.eye(self.dim, dtype=np.float32)
        else:
            self.dim = int(np.prod(observation_space.shape))

    def encode(self, obs) -> np.ndarray:
        if self.one_hot:
            return self._eye[int(obs) - self.start]
        return np.asarray(obs, dtype=np.float32).reshape(self.dim)

    def encode_batch(self, obs) -> np.ndarray:
        if self.one_hot:
            return self._eye[np.asarray(obs, dtype=np.int64).reshape(-1) - self.start]
        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim < 2 or int(np.prod(obs.shape[1:])) != self.dim:
            raise ValueError(f"obs2d must have shape (n, {self.dim}); got {obs.shape}")
        return obs.reshape(len(obs), self.dim)


INITS = ("orthogonal", "uniform")


def make_mlp(
    in_dim: int,
    hidden: Sequence[int],
    out_dim: int,
    activation: str,
    generator: torch.Generator,
    out_gain: float,
    init: str = "orthogonal",
) -> nn.Sequential:
    """An MLP drawn from ``generator``.

    ``init="orthogonal"``: orthogonal weights (gain sqrt(2) hidden, ``out_gain`` output) and
    zero biases (SB3's and CleanRL's PPO). ``init="uniform"``: PyTorch's own ``nn.Linear``
    initialisation, weights and biases uniform in +-1/sqrt(fan_in) (SB3's and CleanRL's DQN);
    ``out_gain`` is then unused.
    """
    if init not in INITS:
        raise ValueError(f"init must be one of {list(INITS)}; got {init!r}")
    layers: list[nn.Module] = []
    sizes = [in_dim, *hidden, out_dim]
    for i in range(len(sizes) - 1):
        lin = nn.Linear(sizes[i], sizes[i + 1])
        last = i == len(sizes) - 2
        if init == "orthogonal":
            nn.init.orthogonal_(lin.weight, gain=out_gain if last else np.sqrt(2),
                                generator=generator)
            nn.init.zeros_(lin.bias)
        else:
            bound = 1.0 / np.sqrt(sizes[i])  # = kaiming_uniform_(a=sqrt(5)), as nn.Linear
            with torch.no_grad():
                lin.weight.uniform_(-bound, bound, generator=generator)
                lin.bias.uniform_(-bound, bound, generator=generator)
        layers.append(lin)
        if not last:
            layers.append(nn.ReLU() if activation == "relu" else nn.Tanh())
    return nn.Sequential(*layers)


class ActsThroughViews:
    """For a live learner that acts through :func:`numpy_views` (``self._views``) of the net
    named by ``ACTING_NET``: it pickles without the views and rebuilds them when unpickled (a
    copied view no longer shares memory with the parameters, so acting would use stale
    weights)."""

    ACTING_NET = ""

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        del state["_views"]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._views = numpy_views(getattr(self, self.ACTING_NET))


def numpy_views(net: nn.Sequential) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(W.T, b)`` numpy views of each Linear layer (shared memory with the parameters)."""
    out = []
    for m in net:
        if isinstance(m, nn.Linear):
            out.append((m.weight.detach().numpy().T, m.bias.detach().numpy()))
    return out


def forward_np(views: list[tuple[np.ndarray, np.ndarray]], x: np.ndarray, relu: bool) -> np.ndarray:
    """The MLP's output for ``x`` (one vector or a batch) in numpy."""
    last = len(views) - 1
    for i, (wt, b) in enumerate(views):
        x = x @ wt + b
        if i != last:
            x = np.maximum(x, 0.0) if relu else np.tanh(x)
    return x


def net_state(prefix: str, net: nn.Module) -> dict[str, np.ndarray]:
    """CPU numpy copies of a module's parameters, keys ``prefix.name``."""
    return {f"{prefix}.{k}": v.detach().cpu().numpy().copy() for k, v in net.state_dict().items()}


def net_shapes(prefix: str, net: nn.Module) -> dict[str, tuple[int, ...]]:
    return {f"{prefix}.{k}": tuple(v.shape) for k, v in net.state_dict().items()}


def load_net(prefix: str, net: nn.Module, state: Mapping[str, np.ndarray]) -> None:
    """Copy ``state``'s ``prefix.*`` arrays into ``net`` in place (keeps numpy views valid)."""
    with torch.no_grad():
        for k, v in net.state_dict().items():
            v.copy_(torch.as_tensor(np.asarray(state[f"{prefix}.{k}"], dtype=np.float32)))


def torch_generator(seed: int | None, rng: np.random.Generator) -> torch.Generator:
    """A torch generator seeded from ``seed`` (or from ``rng`` when seed is None)."""
    gen = torch.Generator()
    gen.manual_seed(int(seed) if seed is not None else int(rng.integers(2**62)))
    return gen
