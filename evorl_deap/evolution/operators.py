"""Variation of whole agents: the tree (instinct) and the learned state together.

``mate`` crosses the trees and gives both children the merge of the parents' learned states
(the paper: "the weights of the network of the parents is averaged"); ``mutate`` mutates the
tree and, with probability ``learned_mutpb``, perturbs the learned state. Both are DEAP-style:
in place, returning tuples, randomness from Python's ``random`` (seeded by the caller).
"""

from __future__ import annotations

import random

import numpy as np

from evorl_deap.bt import cx_bt, mut_bt

__all__ = ["mate", "mutate", "merge_learned", "perturb_learned"]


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


def perturb_learned(state, learner, indpb: float, sigma: float | None = None):
    """A perturbed copy of ``state``, seeded from Python's ``random`` (so ``random.seed`` rules)."""
    if not 0.0 <= indpb <= 1.0:
        raise ValueError(f"learned_indpb must be in [0, 1]; got {indpb!r}")
    rng = np.random.default_rng(random.getrandbits(63))
    return learner.perturb(state, rng, indpb, sigma)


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
    learned_mutpb: float = 0.2,
    learned_indpb: float = 0.1,
    sigma: float | None = None,
    **mut_kwargs,
):
    """Mutate an agent: :func:`~evorl_deap.mut_bt` on the tree, and with probability
    ``learned_mutpb`` its learned state perturbed, each element with probability
    ``learned_indpb`` (the paper: 20% and 10%).

    :param sigma: noise scale of the perturbation (default: the learner config's).
    :returns: ``(ind,)``, changed in place.
    """
    if not 0.0 <= learned_mutpb <= 1.0:
        raise ValueError(f"learned_mutpb must be in [0, 1]; got {learned_mutpb!r}")
    mut_bt(ind, pset, **mut_kwargs)
    state = getattr(ind, "learned", None)
    if state is not None and learner is not None and random.random() < learned_mutpb:
        ind.learned = perturb_learned(state, learner, learned_indpb, sigma)
    return (ind,)
