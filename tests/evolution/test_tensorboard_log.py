"""TensorBoard event files hold every generation's logbook statistics."""

import pytest
from deap import tools

pytest.importorskip("tensorboard")
from tensorboard.backend.event_processing.event_accumulator import (  # noqa: E402
    EventAccumulator,
)

from evorl_deap.evolution.tensorboard_log import logbook_scalars  # noqa: E402
from evorl_deap.evolution.toolbox import evolve  # noqa: E402


def scalars(logdir):
    acc = EventAccumulator(str(logdir))
    acc.Reload()
    return {tag: [(e.step, e.value) for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


def test_event_files_hold_the_logbook(tiny_toolbox, tmp_path):
    _, log, _ = evolve(tiny_toolbox(), ngen=2, verbose=False, tensorboard=tmp_path / "tb")
    got = scalars(tmp_path / "tb")
    assert {"progress/episodes", "progress/nevals", "fitness/max", "fitness/avg",
            "instinct/avg", "size/avg"} <= set(got)
    assert [step for step, _ in got["fitness/max"]] == [0, 1, 2]
    for tag, series in got.items():
        chapter, field = tag.split("/")
        column = (log.select(field) if chapter == "progress"
                  else log.chapters[chapter].select(field))
        assert [v for _, v in series] == pytest.approx(column, rel=1e-6), tag


def test_a_resumed_run_appends_the_remaining_generations(tiny_toolbox, tmp_path):
    ckpt, logdir = tmp_path / "run.ckpt", tmp_path / "tb"
    evolve(tiny_toolbox(), ngen=1, verbose=False, checkpoint=ckpt, tensorboard=logdir)
    evolve(tiny_toolbox(), ngen=2, verbose=False, checkpoint=ckpt, resume=True,
           tensorboard=logdir)
    assert [step for step, _ in scalars(logdir)["fitness/max"]] == [0, 1, 2]


def test_scalars_skip_text_and_non_finite_entries():
    log = tools.Logbook()
    log.record(gen=0, nevals=3, episodes=30, note="x",
               fitness={"max": 1.5, "avg": float("nan")})
    assert logbook_scalars(log) == {"progress/nevals": 3.0, "progress/episodes": 30.0,
                                    "fitness/max": 1.5}
