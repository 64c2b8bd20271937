"""Variation of whole agents: the tree (instinct) and the learned state together.

``mate`` crosses the trees and gives both children the merge of the parents' learned states
(the paper: "the weights of the network of the parents is averaged"). Mutation is two
operators, as the paper's protocol has two rates, each applied with its own probability:
``mutate`` (the tree) and ``mut_learned`` (the learned state).

All are DEAP-style: in place, returning tuples, randomness from Python's ``random`` (seeded by
the caller).
"""

from __future__ import annotations

import random

import numpy as np

from evorl_deap.bt import cx_bt, mut_bt

__all__ = ["mate", "mutate", "mut_learned", "merge_learned", "perturb_learned"]


def merge_learned(states, learner, merge: str = "mean"):
    """Merge parents' learned states; ``None`` (never trained) parents are left out."""
    present = [s for s in states if s is not None]
    if not present:
        return None
    if learner is None:
        raise ValueError("learner is required to merge learned states; got None")
    if len(present) == 1:
        return {k: np.array(v, copy=True) for k, v in present[0].items()}
    return learner.average(present, merge=merge)


def _check_probability(name: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be a number in [0, 1]; got {value!r}")


def perturb_learned(state, learner, indpb: float, sigma: float | None = None):
    """A perturbed copy of ``state``, seeded from Python's ``random`` (so ``random.seed`` rules)."""
    _check_probability("learned_indpb", indpb)
    rng = np.random.default_rng(random.getrandbits(63))
    return learner.perturb(state, rng, indpb, sigma)


def mut_learned(ind, learner, indpb: float = 0.1, sigma: float | None = None):
    """Perturb an agent's learned state, each element with probability ``indpb``.

    The learned-state counterpart of DEAP's ``mutGaussian``: it always mutates; how often it
    is applied is the caller's probability (``learned_mutpb`` of
    :func:`~evorl_deap.ea_evorl`; the paper: 20% of individuals, ``indpb`` 10%). The tree is
    left alone. An agent without a learned state (``None``: never trained, or EA-only) is
    returned unchanged.

    :param learner: the learner config whose ``perturb`` adds the noise (which arrays change
        is the learner's: Q-values for tabular Q, weights and biases for DQN and PPO).
    :param indpb: probability that each element changes.
    :param sigma: noise scale (default: the learner config's ``perturb_sigma``).
    :returns: ``(ind,)``, changed in place.
    """
    _check_probability("indpb", indpb)
    state = getattr(ind, "learned", None)
    if state is None:
        return (ind,)
    if learner is None:
        raise ValueError("mut_learned needs the learner config that perturbs the state; got "
                         "learner=None for an agent with a learned state")
    ind.learned = perturb_learned(state, learner, indpb, sigma)
    return (ind,)


def mate(ind1, ind2, learner=None, merge: str = "mean", **cx_kwargs):
    """Cross two agents: :func:`~evorl_deap.cx_bt` on the trees, merged learned states.

    :param learner: the learner config whose ``average`` merges the states (``None``:
        EA-only, no learned state).
    :param merge: ``"mean"`` (the paper's element-wise mean) or ``"visits"`` (the Q-table's
        visit-weighted merge, ours).
    :param cx_kwargs: passed to :func:`~evorl_deap.cx_bt` (limits, leaf bias).
    :returns: ``(ind1, ind2)``, changed in place.
    """
    child_state = merge_learned(
        [getattr(ind1, "learned", None), getattr(ind2, "learned", None)], learner, merge
    )
    cx_bt(ind1, ind2, **cx_kwargs)
    if child_state is not None:
        ind1.learned = child_state
        ind2.learned = {k: np.array(v, copy=True) for k, v in child_state.items()}
    return ind1, ind2


def mutate(
    ind,
    pset,
    learner=None,
    learned_mutpb: float = 0.0,
    learned_indpb: float = 0.1,
    sigma: float | None = None,
    **mut_kwargs,
):
    """Mutate an agent's tree with :func:`~evorl_deap.mut_bt`; optionally, with probability
    ``learned_mutpb``, also its learned state (:func:`mut_learned` with ``learned_indpb``).

    By default (``learned_mutpb=0``) only the tree changes, and the learned state is mutated
    by its own step, :func:`mut_learned`, with its own probability: the paper's protocol,
    where the two mutations are independent. ``learned_mutpb > 0`` is for loops that apply a
    single mutation operator (DEAP's ``varAnd``); the learned state is then perturbed only in
    individuals whose tree mutates (``mutpb * learned_mutpb`` of them), and no
    ``mutate_learned`` step may be registered as well, or states are perturbed twice.

    :param sigma: noise scale of the perturbation (default: the learner config's).
    :returns: ``(ind,)``, changed in place.
    """
    _check_probability("learned_mutpb", learned_mutpb)
    mut_bt(ind, pset, **mut_kwargs)
    state = getattr(ind, "learned", None)
    if state is not None and learner is not None and learned_mutpb > 0 \
            and random.random() < learned_mutpb:
        ind.learned = perturb_learned(state, learner, learned_indpb, sigma)
    return (ind,)
