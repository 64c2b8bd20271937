"""Pieces shared by the stacked network learners (:class:`StackedDQN`, :class:`StackedPPO`).

Each member's weights are one flat row of a ``(members, parameters)`` tensor; these helpers
build the members, view a row as layers, and take each member's own clipped Adam step.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch

ADAM_BETAS = (0.9, 0.999)


def build_agents(config, kind: type, observation_space, action_space,
                 states: Sequence[Mapping[str, np.ndarray] | None],
                 seeds: Sequence[int | None], *, prepare=None) -> list:
    """One live agent per member: ``config.build(..., seed=seeds[i])`` (with the config that
    ``prepare(config)`` returns, if given), then ``set_state(states[i])`` unless it is ``None``.

    :raises TypeError: if ``config`` is not a ``kind``.
    :raises ValueError: if the lengths differ or are 0, or a state does not fit the networks.
    """
    if not isinstance(config, kind):
        raise TypeError(f"config must be a {kind.__name__}; got {type(config).__name__}")
    if len(states) != len(seeds) or len(seeds) == 0:
        raise ValueError(f"states and seeds must have one entry per member (>= 1); got "
                         f"{len(states)} and {len(seeds)}")
    maker = config if prepare is None else prepare(config)
    agents = []
    for state, seed in zip(states, seeds):
        agent = maker.build(observation_space, action_space, seed=seed)
        if state is not None:
            agent.set_state(state)
        agents.append(agent)
    return agents


def adam_rows(agents: Sequence, params_of) -> tuple[torch.Tensor, torch.Tensor, np.ndarray]:
    """Each agent's Adam first and second moments as flat rows (parameters in the order of
    ``params_of(agent)``, each flattened) and its step count; zeros for a fresh optimizer."""
    rows_m, rows_v, steps = [], [], np.zeros(len(agents), dtype=np.int64)
    for i, a in enumerate(agents):
        params = list(params_of(a))
        st = [a.optimizer.state.get(p, {}) for p in params]
        if all("exp_avg" in x for x in st):
            rows_m.append(torch.cat([x["exp_avg"].reshape(-1) for x in st]))
            rows_v.append(torch.cat([x["exp_avg_sq"].reshape(-1) for x in st]))
            steps[i] = int(st[0]["step"])
        else:
            size = sum(p.numel() for p in params)
            rows_m.append(torch.zeros(size))
            rows_v.append(torch.zeros(size))
    return torch.stack(rows_m), torch.stack(rows_v), steps


def row_state(layers: Sequence[tuple[torch.Tensor, torch.Tensor]], prefix: str
              ) -> dict[str, np.ndarray]:
    """``{prefix}.{2j}.weight`` / ``.bias`` copies of one row's layers (a ``Sequential`` of
    Linear and activation modules names its Linear layers 0, 2, 4, ...)."""
    out = {}
    for j, (w, b) in enumerate(layers):
        out[f"{prefix}.{2 * j}.weight"] = w[0].numpy().copy()
        out[f"{prefix}.{2 * j}.bias"] = b[0].numpy().copy()
    return out


def layer_views(flat: torch.Tensor, shapes: Sequence[tuple[int, int]]
                ) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """``(weight (k, out, in), bias (k, out))`` views of each layer of the flat rows ``flat``,
    for layers of ``(out, in)`` ``shapes`` laid out weight then bias, layer after layer."""
    out, o, k = [], 0, flat.shape[0]
    for rows, cols in shapes:
        w = flat[:, o:o + rows * cols].reshape(k, rows, cols)
        o += rows * cols
        out.append((w, flat[:, o:o + rows]))
        o += rows
    return out


def clipped_adam_step(grad: torch.Tensor, m: torch.Tensor, v: torch.Tensor, steps: np.ndarray,
                      lr, max_grad_norm: float, eps: float) -> torch.Tensor:
    """Each row's gradient-norm clip and Adam step, as ``clip_grad_norm_`` and ``torch.optim.Adam``
    take them for one network.

    :param grad: ``(k, P)`` gradients, one member per row.
    :param m: ``(k, P)`` first moments, updated in place.
    :param v: ``(k, P)`` second moments, updated in place.
    :param steps: each row's Adam step count, this step included (float64).
    :param lr: the step size, one for all rows or one per row.
    :returns: the ``(k, P)`` update to subtract from the parameters.
    """
    norm = grad.pow(2).sum(dim=1, keepdim=True).sqrt()
    grad = grad * torch.clamp(max_grad_norm / (norm + 1e-6), max=1.0)
    b1, b2 = ADAM_BETAS
    step_size = torch.from_numpy(np.asarray(lr / (1.0 - b1 ** steps))).float()[:, None]
    bc2_sqrt = torch.from_numpy(np.sqrt(1.0 - b2 ** steps)).float()[:, None]
    m.lerp_(grad, 1.0 - b1)
    v.mul_(b2).addcmul_(grad, grad, value=1.0 - b2)
    denom = (v.sqrt() / bc2_sqrt).add_(eps)
    return step_size * (m / denom)
