"""A finished run's ``summary.json``: what the tables, the status and ``show`` read."""

from __future__ import annotations

from typing import Any

from evorl_deap.envs import env_spec
from evorl_deap.experiments.spec import RunConfig

__all__ = ["finished_summary", "reward_threshold", "solved_at"]


def reward_threshold(env_id: str) -> float | None:
    """The env's registered reward threshold (``None`` where it has none)."""
    value = env_spec(env_id).reward_threshold
    return None if value is None else float(value)


def solved_at(rows: list[dict], threshold: float | None) -> int | None:
    """Training episodes at the first logbook row whose best fitness reached ``threshold``."""
    if threshold is None:
        return None
    for row in rows:
        if row.get("fitness_max") is not None and row["fitness_max"] >= threshold:
            return int(row["episodes"])
    return None


def finished_summary(config: RunConfig, rows: list[dict], best: dict[str, Any],
                     wall_seconds: float, episodes_before: int = 0) -> dict[str, Any]:
    """``summary.json``: the configuration, the last logbook row's totals and fitness, whether
    (and when) the env's reward threshold was reached, the session's cost (``wall_seconds``;
    ``session_episodes``: the episodes after ``episodes_before``), and ``best`` (the final
    agent's fields, :mod:`~evorl_deap.experiments.families`)."""
    last = rows[-1]
    threshold = reward_threshold(config.env_id)
    final = last.get("fitness_max")
    return {
        "name": config.name,
        "status": "finished",
        **{k: v for k, v in config.to_dict().items()},
        "generations": len(rows),
        "episodes": int(last["episodes"]),
        "steps": int(last["steps"]),
        "eval_steps": int(last["eval_steps"]),
        "final_best": final,
        "final_avg": last.get("fitness_avg"),
        "final_instinct_ratio": last.get("instinct_avg", 0.0),
        "reward_threshold": threshold,
        "solved": bool(threshold is not None and final is not None and final >= threshold),
        "solved_at": solved_at(rows, threshold),
        "wall_seconds": round(wall_seconds, 3),
        "session_episodes": int(last["episodes"]) - episodes_before,
        **best,
    }
