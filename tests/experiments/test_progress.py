"""When a run's progress reaches its folder (evorl_deap/experiments/progress.py)."""

from __future__ import annotations

from deap import tools

from evorl_deap.experiments import folder as fs
from evorl_deap.experiments.progress import Progress


def _logbook(*rows: tuple[int, float]) -> tools.Logbook:
    log = tools.Logbook()
    for gen, (episodes, best) in enumerate(rows):
        log.record(gen=gen, nevals=1, episodes=episodes, steps=10 * episodes, eval_steps=0,
                   fitness={"avg": best, "std": 0.0, "min": best, "max": best})
    return log


def test_an_rl_only_logbook_is_written_every_generations_worth_and_when_solved(tmp_path):
    """Evaluations come every 10 episodes, the logbook files every ``every``; with
    ``stop_at`` the evaluation that reaches the threshold (the run's last under the stopping
    rule) is written too, as is the budget's end."""
    cases = [
        (dict(stop_at=None), [(10, 20.0), (20, 199.0)], False),
        (dict(stop_at=195.0), [(10, 20.0)], False),
        (dict(stop_at=195.0), [(10, 20.0), (20, 199.0)], True),
        (dict(stop_at=None), [(300, 20.0)], True),  # every
        (dict(stop_at=None), [(990, 20.0), (1000, 20.0)], True),  # the budget
    ]
    for i, (kwargs, rows, written) in enumerate(cases):
        folder = tmp_path / str(i)
        folder.mkdir()
        bar = Progress(1000, "run", enabled=False, folder=folder, every=300, **kwargs)
        log = _logbook(*rows)
        bar.on_eval(len(rows) - 1, log)
        assert (folder / fs.LOGBOOK_CSV).exists() is written, (kwargs, rows)
        if written:
            assert [r["episodes"] for r in fs.read_logbook(folder)] == [e for e, _ in rows]
