"""Exploration schedules that follow a learner's lineage age.

The age of a learned state is the number of infancy episodes trained by it and its ancestors
(averaged in the mate). ``"constant"`` keeps one value (ours; the paper states no epsilon);
``"age"`` moves linearly from ``start`` to ``end`` over ``decay`` episodes of age and then stays
at ``end``. An RL-only learner's age is just its own episode count, so ``"age"`` is then the
familiar decaying epsilon; inside Evo-RL a lineage keeps decaying across generations instead of
restarting each infancy (the largest single effect we measured).
"""

from __future__ import annotations

__all__ = ["linear_by_age", "scheduled_value"]


def linear_by_age(age: float, start: float, end: float, decay: float) -> float:
    """``start`` at age 0, ``end`` from age ``decay`` on, linear in between."""
    if decay <= 0 or age >= decay:
        return float(end)
    frac = max(float(age), 0.0) / decay
    return float(start + (end - start) * frac)


def scheduled_value(
    schedule: str, constant: float, age: float, start: float, end: float, decay: float
) -> float:
    """The value of a ``"constant"`` or ``"age"`` schedule at ``age``."""
    if schedule == "constant":
        return float(constant)
    return linear_by_age(age, start, end, decay)
