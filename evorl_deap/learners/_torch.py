"""Small torch helpers shared by the neural learners (DQN, PPO): the observation encoder,
the initial networks and their random generator."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from evorl_deap.learners.base import OBS_ENCODINGS, check_choice


class ObsEncoder:
    """Turns observations of a space into float32 vectors: flatten a ``Box``
    (``encoding="none"``), one-hot a ``Discrete`` space (``"one_hot"``, one input per state);
    ``"auto"`` picks by the space.

    :param learner: the learner's name, for error messages.
    :raises ValueError: for an unknown encoding or one that does not fit the space.
    :raises TypeError: for a space that is neither ``Box`` nor ``Discrete``.
    """

    def __init__(self, observation_space: spaces.Space, encoding: str, learner: str):
        check_choice("obs_encoding", encoding, OBS_ENCODINGS)
        self.one_hot = isinstance(observation_space, spaces.Discrete)
        if self.one_hot:
            if encoding == "none":
                raise ValueError(
                    f"observation_space is {observation_space}: {learner} needs vector "
                    f"observations; pass obs_encoding='one_hot' (or 'auto') to encode the states"
                )
            self.start = int(observation_space.start)
            self.dim = int(observation_space.n)
            self._eye = np.eye(self.dim, dtype=np.float32)
        elif isinstance(observation_space, spaces.Box):
            if encoding == "one_hot":
                raise ValueError(
                    f"obs_encoding='one_hot' applies to Discrete observation spaces; use 'none' "
                    f"or 'auto' for {type(observation_space).__name__}"
                )
            self.dim = int(np.prod(observation_space.shape))
        else:
            raise TypeError(
                f"observation_space must be a Box or Discrete space for {learner}; got "
                f"{type(observation_space).__name__}"
            )

    def encode_batch(self, obs) -> np.ndarray:
        if self.one_hot:
            return self._eye[np.asarray(obs, dtype=np.int64).reshape(-1) - self.start]
        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim < 2 or int(np.prod(obs.shape[1:])) != self.dim:
            raise ValueError(f"obs2d must have shape (n, {self.dim}); got {obs.shape}")
        return obs.reshape(len(obs), self.dim)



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


def torch_generator(seed: int | None, rng: np.random.Generator) -> torch.Generator:
    """A torch generator seeded from ``seed`` (or from ``rng`` when seed is None)."""
    gen = torch.Generator()
    gen.manual_seed(int(seed) if seed is not None else int(rng.integers(2**62)))
    return gen


@contextmanager
def subnormals_flushed() -> Iterator[None]:
    """Float arithmetic inside reads and writes subnormal numbers (below 1.2e-38 in float32)
    as zero (the x86 FTZ/DAZ flags); off again after.

    A training step needs it for speed, not for its numbers: Adam's first moment of a
    weight whose gradient has gone to zero decays through the subnormals, where each
    elementwise op is ten to twenty times slower. Flushing them to zero changes the moment
    by less than 1.2e-38 and the weight's update by less than ``10 * lr * 1.2e-38 / eps``
    (Adam's bias-corrected step is at most ``10 * lr``): 1.2e-32 at our settings, below the
    rounding of any weight larger than about 1e-24 in magnitude (a weight that is exactly 0
    stays 0 instead of moving to a subnormal).
    """
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(False)
