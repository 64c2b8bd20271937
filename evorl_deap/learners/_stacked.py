"""What the stacked network learners (:class:`StackedDQN`, :class:`StackedPPO`) share.

Each member's weights are one flat row of a ``(members, parameters)`` tensor (each Linear
layer's weight ``(out, in)`` then bias, layer after layer, network after network);
:class:`NetStack` holds the rows, Adam's moments, the transition buffers, the random generators
and the learned-state rules. A gradient step for the members that train at once is one batched
forward (``torch.baddbmm``) and one backward of the *sum* of their losses: members share no
parameters, so each member's gradient is exactly that of its own loss. The gradient-norm clip
and the Adam step (:func:`clipped_adam_step`, the arithmetic of ``clip_grad_norm_`` and
``torch.optim.Adam``) then run per member on the stacked rows. A member's random draws are its
own, in a fixed order, so its results do not depend on who else is in the stack except through
float rounding (batched matrix products sum in another order than one network's).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch
from numba import njit

from evorl_deap.kernels import interruptible
from evorl_deap.learners._torch import ObsEncoder, torch_generator
from evorl_deap.learners.base import discrete_actions
from evorl_deap.learners.member import Stack
from evorl_deap.learners.state import check_shapes

ADAM_BETAS = (0.9, 0.999)
_TINY = float(np.finfo(np.float32).tiny)


def initial_rows(nets: Sequence[torch.nn.Sequential]) -> tuple[torch.Tensor, list]:
    """The flat rows of freshly drawn networks (one member per row: each Linear layer's
    weight then bias, layer after layer, network after network) and the ``(out, in)`` shapes
    of the layers of one member."""
    linears = [m for m in nets if isinstance(m, torch.nn.Linear)]
    shapes = [tuple(lin.weight.shape) for lin in linears]
    return torch.cat([t.detach().reshape(-1) for lin in linears
                      for t in (lin.weight, lin.bias)]), shapes


def row_keys(nets: Sequence[tuple[str, int]], prefix: str = "") -> list[str]:
    """The learned-state keys of a row's arrays in row order: for each ``(name, layers)`` of
    ``nets``, ``{prefix}{name}.{2j}.weight`` and ``.bias`` of each layer ``j`` (a
    ``Sequential`` of Linear and activation modules names its Linear layers 0, 2, 4, ...)."""
    return [f"{prefix}{name}.{2 * j}.{part}" for name, layers in nets for j in range(layers)
            for part in ("weight", "bias")]


def state_row(state: Mapping[str, np.ndarray], nets: Sequence[tuple[str, int]],
              prefix: str = "") -> torch.Tensor:
    """One flat row (float32) from a checked state's arrays :func:`row_keys` names."""
    return torch.cat([torch.from_numpy(np.ascontiguousarray(state[key], dtype=np.float32))
                      .reshape(-1) for key in row_keys(nets, prefix)])


def adam_from_state(state: Mapping[str, np.ndarray], nets: Sequence[tuple[str, int]]
                    ) -> tuple[torch.Tensor, torch.Tensor, int] | None:
    """Inherited Adam moments as flat rows and the step count, or ``None`` if ``state`` has
    no ``adam_step``. A step count that rounds to 0 gives fresh (zero) moments.

    :raises ValueError: if a second moment is negative or not finite, or the step count is
        invalid.
    """
    if "adam_step" not in state:
        return None
    step = float(state["adam_step"])
    if not np.isfinite(step) or step < 0:
        raise ValueError(f"state['adam_step'] must be finite and >= 0; got {step!r}")
    step = int(round(step))
    m = state_row(state, nets, "adam_m.")
    if step == 0:
        return torch.zeros_like(m), torch.zeros_like(m), 0
    for key in row_keys(nets, "adam_v."):
        v = np.asarray(state[key], dtype=np.float32)
        if (v < 0).any() or not np.isfinite(v).all():
            raise ValueError(f"state['{key}'] must be finite and >= 0")
    return m, state_row(state, nets, "adam_v."), step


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


def clipped_adam_step(params: torch.Tensor, grad: torch.Tensor, m: torch.Tensor,
                      v: torch.Tensor, steps: np.ndarray, lr, max_grad_norm: float,
                      eps: float) -> None:
    """Each row's gradient-norm clip and Adam step, as ``clip_grad_norm_`` and ``torch.optim.Adam``
    take them for one network, applied to ``params`` in place.

    :param params: ``(k, P)`` parameters, one member per row (C-contiguous float32).
    :param grad: ``(k, P)`` gradients; overwritten.
    :param m: ``(k, P)`` first moments, updated in place.
    :param v: ``(k, P)`` second moments, updated in place.
    :param steps: each row's Adam step count, this step included (float64).
    :param lr: the step size, one for all rows or one per row.
    """
    # In place, so no (k, P) temporary is allocated. The fused lerp and addcmul and the sqrt
    # (not exactly rounded) stay torch's; the exactly rounded rest is one pass (_adam_apply).
    # torch's sqrt is an order of magnitude slower on zeros (the moments of weights that had
    # no gradient yet), so it takes the smallest normal float there and _adam_apply the 0.
    norm = grad.pow(2).sum(dim=1, keepdim=True).sqrt()
    grad.mul_(torch.clamp(max_grad_norm / (norm + 1e-6), max=1.0))
    b1, b2 = ADAM_BETAS
    step_size = np.asarray(lr / (1.0 - b1 ** steps)).astype(np.float32)
    bc2_sqrt = np.sqrt(1.0 - b2 ** steps).astype(np.float32)
    m.lerp_(grad, 1.0 - b1)
    v.mul_(b2).addcmul_(grad, grad, value=1.0 - b2)
    root = torch.clamp_min(v, _TINY, out=grad).sqrt_()
    _adam_apply(params.detach().numpy(), m.numpy(), v.numpy(), root.numpy(),
                np.broadcast_to(step_size, steps.shape), bc2_sqrt, np.float32(eps))


@interruptible
@njit(cache=True, error_model="numpy")
def _adam_apply(params, m, v, root, step_size, bc2_sqrt, eps):
    # params -= step_size * (m / (sqrt(v) / bc2_sqrt + eps)) per row, root = sqrt(v) where v is
    # not 0, in float32: the torch expression's exactly rounded operations in its order (no
    # fused multiply-add), so the same bits as it, in one pass instead of five.
    for r in range(params.shape[0]):
        s, b = step_size[r], bc2_sqrt[r]
        for j in range(params.shape[1]):
            sq = root[r, j] if v[r, j] != 0 else np.float32(0)
            params[r, j] -= s * (m[r, j] / (sq / b + eps))


class MemberRows:
    """Rows ``members`` of ``(n, P)`` stacked tensors: a view where they are consecutive (the
    common case: every member trains at once), else a copy (``index_select``) that
    :meth:`put` writes back."""

    def __init__(self, members: np.ndarray) -> None:
        first, k = int(members[0]), int(members.size)
        self.view = bool(members[-1] - first == k - 1 and (np.diff(members) == 1).all())
        self.rows = slice(first, first + k)
        self.index = None if self.view else torch.from_numpy(members)

    def take(self, stacked: torch.Tensor) -> torch.Tensor:
        """The rows: a view of ``stacked`` or a copy."""
        return stacked[self.rows] if self.view else stacked.index_select(0, self.index)

    def put(self, stacked: torch.Tensor, rows: torch.Tensor) -> None:
        """Write ``rows`` into the member rows of ``stacked`` (nothing to do where ``rows`` is
        the view :meth:`take` gave)."""
        if self.index is not None:
            stacked.index_copy_(0, self.index, rows)
        elif rows.data_ptr() != stacked[self.rows].data_ptr():
            stacked[self.rows] = rows


def check_members(members, n: int) -> np.ndarray:
    """``members`` as a 1-d int64 array of indices in ``[0, n)``.

    :raises ValueError: for another shape or dtype, or an index out of range.
    """
    members = np.asarray(members)
    if members.ndim != 1 or (members.size and not np.issubdtype(members.dtype, np.integer)):
        raise ValueError(f"members must be a 1-d int array of member indices; got "
                         f"{members.dtype} of shape {members.shape}")
    members = members.astype(np.int64, copy=False)
    if members.size and (members.min() < 0 or members.max() >= n):
        raise ValueError(f"members must be in [0, {n}); got {members.tolist()}")
    return members


class NetStack(Stack):
    """The weights, Adam moments, transition buffers and random generators of many network
    learners, and their one-row face: ``act`` and ``observe`` take the observations themselves
    (the tabular learner takes cells), so one row is a batch of one. A subclass draws one
    member's networks (``draw``) and names them with their numbers of layers (``nets``)."""

    def __init__(self, config, encoder: ObsEncoder, n_actions: int,
                 seeds: Sequence[int | None], capacity: int) -> None:
        torch.set_num_threads(config.num_threads)
        self.config = config
        self.gamma = float(config.gamma)
        self.n_actions = n_actions
        self.encoder = encoder
        n = len(seeds)
        self.n = n
        self.rngs = [np.random.default_rng(s) for s in seeds]
        rows = [initial_rows(self.draw(torch_generator(s, g))) for s, g in zip(seeds, self.rngs)]
        #: ``(out, in)`` of each layer, network after network; a member is one row of
        #: :attr:`flat`.
        self.shapes = rows[0][1]
        self.flat = torch.stack([r for r, _ in rows])
        self._m = torch.zeros_like(self.flat)
        self._v = torch.zeros_like(self.flat)
        self._adam_steps = np.zeros(n, dtype=np.int64)
        #: Gradient steps each member took since the stack was built.
        self.grad_steps = np.zeros(n, dtype=np.int64)
        self.age = np.zeros(n, dtype=np.float64)
        #: Transitions observed by each member since the stack was built (skipped ones too).
        self.steps = np.zeros(n, dtype=np.int64)
        dim = encoder.dim
        self._obs = np.zeros((n, capacity, dim), dtype=np.float32)
        self._next = np.zeros((n, capacity, dim), dtype=np.float32)
        self._act = np.zeros((n, capacity), dtype=np.int64)
        self._rew = np.zeros((n, capacity), dtype=np.float32)
        self._disc = np.zeros((n, capacity), dtype=np.float32)
        self._term = np.zeros((n, capacity), dtype=np.float32)
        #: Transitions in each member's buffer.
        self.size = np.zeros(n, dtype=np.int64)

    @classmethod
    def layout(cls, config, observation_space, action_space, binning, env_id
               ) -> tuple[ObsEncoder, int]:
        """The observation encoder and the number of actions (``binning`` and ``env_id`` are
        not used)."""
        name = cls.CONFIG.__name__
        n_actions = discrete_actions(action_space, name)
        return ObsEncoder(observation_space, config.obs_encoding, name), n_actions

    def layers(self, flat: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """``(weight (k, out, in), bias (k, out))`` views of each layer of flat rows ``flat``."""
        return layer_views(flat, self.shapes)

    def _row_state(self, flat: torch.Tensor, member: int, nets: Sequence | None = None,
                   prefix: str = "") -> dict[str, np.ndarray]:
        """Copies of member ``member``'s row of ``flat`` as learned-state arrays, named by
        :func:`row_keys` of ``nets`` (default: :meth:`nets`)."""
        arrays = [t[0].numpy().copy() for w, b in self.layers(flat[member:member + 1])
                  for t in (w, b)]
        return dict(zip(row_keys(nets or self.nets(), prefix), arrays))

    def _row_shapes(self, nets: Sequence | None = None) -> dict[str, tuple[int, ...]]:
        """The keys :meth:`_row_state` gives a row, with their shapes."""
        dims = [dim for rows, cols in self.shapes for dim in ((rows, cols), (rows,))]
        return dict(zip(row_keys(nets or self.nets()), dims))

    def state(self, member: int) -> dict[str, np.ndarray]:
        """Member ``member``'s learned state: the weights of each network, ``age``, and with
        ``inherit_optimizer`` Adam's ``adam_m.*`` / ``adam_v.*`` / ``adam_step``."""
        out = self._row_state(self.flat, member)
        out["age"] = np.array(self.age[member], dtype=np.float64)
        if self.config.inherit_optimizer:
            out.update(self._row_state(self._m, member, prefix="adam_m."))
            out.update(self._row_state(self._v, member, prefix="adam_v."))
            out["adam_step"] = np.array(float(self._adam_steps[member]), dtype=np.float64)
        return out

    def _check(self, state: Mapping[str, np.ndarray], optional: dict | None = None
               ) -> dict[str, np.ndarray]:
        """``state`` checked (:func:`~evorl_deap.learners.state.check_shapes`): the weights
        and age are required; Adam's moments, if the config inherits them, and each group of
        ``optional`` may be absent."""
        expected = self._row_shapes()
        optional = dict(optional or {})
        if self.config.inherit_optimizer:  # Adam's moments of each weight, and its step count
            adam = {f"adam_{mv}.{k}": s for k, s in expected.items() for mv in ("m", "v")}
            optional["adam"] = {**adam, "adam_step": ()}
        expected["age"] = ()
        return check_shapes(state, expected, optional)

    def _set(self, member: int, checked: Mapping[str, np.ndarray]) -> None:
        """Load the weights, age and (if present) Adam state of a state from :meth:`_check`
        (moments and step count stay as they are where the state has none)."""
        adam = adam_from_state(checked, self.nets())
        self.flat[member] = state_row(checked, self.nets())
        if adam is not None:
            self._m[member], self._v[member], self._adam_steps[member] = adam
        self.age[member] = float(checked["age"])

    def _store(self, ms: np.ndarray, pos: np.ndarray, store: np.ndarray, obs, next_obs,
               actions, rewards, discounts, terminated) -> None:
        """Write the ``store`` rows of a transition batch at ``pos`` of members ``ms``."""
        self._obs[ms, pos] = self.encoder.encode_batch(np.asarray(obs)[store])
        self._next[ms, pos] = self.encoder.encode_batch(np.asarray(next_obs)[store])
        self._act[ms, pos] = np.asarray(actions)[store]
        self._rew[ms, pos] = np.asarray(rewards)[store]
        self._disc[ms, pos] = np.asarray(discounts)[store]
        self._term[ms, pos] = np.asarray(terminated, dtype=bool)[store]

    def keys(self, obs: np.ndarray) -> np.ndarray:
        """A batch of observations as ``act`` and ``observe`` take them (itself)."""
        return np.asarray(obs)

    def key(self, obs) -> np.ndarray:
        """One observation as :meth:`act_one` and :meth:`observe_one` take it (a copy)."""
        return np.array(obs)

    def act_one(self, member: int, obs: np.ndarray, explore: bool = True) -> int:
        """``act`` of one row."""
        return int(self.act(np.array([member]), obs[None], explore)[0])

    def observe_one(self, member: int, obs: np.ndarray, action: int, reward: float,
                    next_obs: np.ndarray, discount: float, terminated: bool,
                    feedback: bool = True) -> None:
        """``observe`` of one row."""
        self.observe(np.array([member]), obs[None], np.array([int(action)]),
                     np.array([float(reward)]), next_obs[None], np.array([float(discount)]),
                     np.array([bool(terminated)]), np.array([bool(feedback)]))


def transposed_rows(flat: torch.Tensor, shapes: Sequence[tuple[int, int]]
                    ) -> tuple[torch.Tensor, list[torch.Tensor]]:
    """Flat rows re-laid for an update: ``(rows, views)``, where ``rows`` (k, P) holds each
    layer's ``W.T`` and ``b`` one after another and ``views`` are its ``W.T (k, in, out)`` and
    ``b (k, 1, out)`` views. The views are the autograd leaves (no view nodes to walk back),
    ``rows`` takes the elementwise Adam step in one go."""
    k = flat.shape[0]
    rows = torch.cat([t for w, b in layer_views(flat, shapes)
                      for t in (w.transpose(1, 2).reshape(k, -1), b)], dim=1)
    views, o = [], 0
    for out, inp in shapes:
        views.append(rows[:, o:o + inp * out].view(k, inp, out))
        o += inp * out
        views.append(rows[:, o:o + out].view(k, 1, out))
        o += out
    return rows, views


def flat_rows(leaves: Sequence[torch.Tensor]) -> torch.Tensor:
    """Flat rows of :func:`transposed_rows`' views (its inverse)."""
    k = leaves[0].shape[0]
    return torch.cat([t.transpose(1, 2).reshape(k, -1) if i % 2 == 0 else t.reshape(k, -1)
                      for i, t in enumerate(leaves)], dim=1)


def mlp_forward(leaves: Sequence[torch.Tensor], x: torch.Tensor, activation=torch.tanh
                ) -> torch.Tensor:
    """Batched MLP: ``x`` (k, rows, in) through per-member ``[W.T, b, W.T, b, ...]``
    (``W.T`` (k, in, out), ``b`` (k, 1, out)), ``activation`` between the layers."""
    last = len(leaves) // 2 - 1
    for i in range(last + 1):
        x = torch.baddbmm(leaves[2 * i + 1], x, leaves[2 * i])
        if i != last:
            x = activation(x)
    return x
