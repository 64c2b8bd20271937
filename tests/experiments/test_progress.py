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


def test_an_rl_only_logbook_is_written_every_generations_worth_and_at_the_budget(tmp_path):
    """Evaluations come every 10 episodes, the logbook files every ``every`` and at the
    budget's end (a lockstep run that stops solved is written whole as it stops:
    test_lockstep_runs)."""
    cases = [
        ([(10, 20.0), (20, 199.0)], False),
        ([(300, 20.0)], True),  # every
        ([(990, 20.0), (1000, 20.0)], True),  # the budget
    ]
    for i, (rows, written) in enumerate(cases):
        folder = tmp_path / str(i)
        folder.mkdir()
        bar = Progress(1000, "run", enabled=False, folder=folder, every=300)
        log = _logbook(*rows)
        bar.on_eval(len(rows) - 1, log)
        assert (folder / fs.LOGBOOK_CSV).exists() is written, rows
        if written:
            assert [r["episodes"] for r in fs.read_logbook(folder)] == [e for e, _ in rows]
