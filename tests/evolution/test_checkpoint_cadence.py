"""How often a run's checkpoint is written (``checkpoint_every``, ``checkpoint_seconds``)."""

import random
from functools import partial

import pytest
from deap import tools

from evorl_deap import algorithms
from evorl_deap.evolution import ea_evorl, generations
from evorl_deap.evolution.checkpoint import load_checkpoint

from .test_loop import interrupt_at, run, same_populations


@pytest.fixture
def writes(monkeypatch):
    """The generation of every checkpoint written, in order."""
    seen = []
    real = generations.save_checkpoint

    def counting(path, payload, digest):
        seen.append(payload["gen"])
        real(path, payload, digest)

    monkeypatch.setattr(generations, "save_checkpoint", counting)
    return seen


def test_every_generation_is_written_once(tiny_toolbox, tmp_path, writes):
    """The end does not write again the generation the file already holds."""
    run(tiny_toolbox(), ngen=3, checkpoint=tmp_path / "c.pkl")
    assert writes == [0, 1, 2, 3]


def test_a_long_wait_writes_generation_zero_and_the_end(tiny_toolbox, tmp_path, writes):
    ckpt = tmp_path / "c.pkl"
    held = []
    pop, log = run(tiny_toolbox(), ngen=3, checkpoint=ckpt, checkpoint_seconds=3600,
                   on_generation=lambda gen, p, lb: held.append(load_checkpoint(ckpt)["gen"]))
    assert writes == [0, 3]
    assert held == [0, 0, 0, 0]
    full_pop, full_log = run(tiny_toolbox(), ngen=3)
    assert log == full_log
    same_populations(full_pop, pop)


def test_an_interrupt_writes_the_last_generation_and_resumes_exactly(tiny_toolbox, tmp_path,
                                                                    writes):
    ckpt = tmp_path / "c.pkl"
    with pytest.raises(KeyboardInterrupt):
        run(tiny_toolbox(), ngen=3, checkpoint=ckpt, checkpoint_seconds=3600,
            on_generation=partial(interrupt_at, 2))
    assert writes == [0, 2] and load_checkpoint(ckpt)["gen"] == 2
    pop, log = run(tiny_toolbox(), ngen=3, checkpoint=ckpt, resume=True,
                   checkpoint_seconds=3600)
    full_pop, full_log = run(tiny_toolbox(), ngen=3)
    assert log == full_log
    same_populations(full_pop, pop)
    assert writes == [0, 2, 3]  # the resumed run wrote only its end


@pytest.mark.parametrize("bad", [-1.0, float("inf"), float("nan")])
def test_a_bad_wait_is_one_clear_line(tiny_toolbox, bad):
    with pytest.raises(ValueError, match="checkpoint_seconds must be a finite number >= 0"):
        run(tiny_toolbox(), ngen=1, checkpoint_seconds=bad)


@pytest.mark.parametrize("algorithm", ["eaMuPlusLambda", "eaMuCommaLambda"])
def test_deaps_loops_take_the_wait_too(tiny_toolbox, tmp_path, writes, algorithm):
    tb = tiny_toolbox()
    random.seed(0)
    pop = tb.population(n=4)
    getattr(algorithms, algorithm)(pop, tb, 4, 6, 0.5, 0.3, 3, verbose=False, seed=1,
                                   checkpoint=tmp_path / "c.pkl", checkpoint_seconds=3600)
    assert writes == [0, 3]


class _StatsStoppedAt(tools.MultiStatistics):
    """The default statistics, with Ctrl-C arriving as generation ``gen``'s row is compiled:
    after the population became that generation's, before its row is in the logbook."""

    def __init__(self, gen):
        super().__init__(**generations.default_stats())
        self.calls, self.stop = 0, gen + 1

    def compile(self, data):
        self.calls += 1
        if self.calls == self.stop:
            raise KeyboardInterrupt
        return super().compile(data)


def _record_stopped_at(gen):
    """``Logbook.record`` with Ctrl-C arriving just after generation ``gen``'s row is in the
    logbook, before the generation is closed."""
    real = tools.Logbook.record

    def stopped(self, **infos):
        real(self, **infos)
        if self.chapters and infos.get("gen") == gen:
            raise KeyboardInterrupt

    return stopped


@pytest.mark.parametrize("where", ["row compiled", "row recorded"])
def test_an_interrupt_inside_a_generation_resumes_exactly(tiny_toolbox, tmp_path, monkeypatch,
                                                          where):
    """A Ctrl-C between the population's replacement and the generation's close writes the
    previous generation as it was: its population and its logbook, not the half-closed one's."""
    ckpt = tmp_path / "c.pkl"
    kwargs = {"stats": _StatsStoppedAt(2)} if where == "row compiled" else {}
    if where == "row recorded":
        monkeypatch.setattr(tools.Logbook, "record", _record_stopped_at(2))
    with pytest.raises(KeyboardInterrupt):
        run(tiny_toolbox(), ngen=3, checkpoint=ckpt, checkpoint_seconds=3600, **kwargs)
    monkeypatch.undo()
    state = load_checkpoint(ckpt)
    assert state["gen"] == 1 and [row["gen"] for row in state["logbook"]] == [0, 1]
    pop, log = run(tiny_toolbox(), ngen=3, checkpoint=ckpt, resume=True)
    full_pop, full_log = run(tiny_toolbox(), ngen=3)
    assert log == full_log
    same_populations(full_pop, pop)


def test_an_interrupt_while_the_end_is_written_still_keeps_the_end(tiny_toolbox, tmp_path,
                                                                   monkeypatch):
    """Ctrl-C (or a grid's SIGTERM) cutting the last generation's write short: it is written
    again before the stop goes on, so the file does not fall back to an earlier generation."""
    ckpt, real, cut = tmp_path / "c.pkl", generations.save_checkpoint, []

    def cut_once(path, payload, digest):
        if payload["gen"] == 3 and not cut:
            cut.append(payload["gen"])
            raise KeyboardInterrupt
        real(path, payload, digest)

    monkeypatch.setattr(generations, "save_checkpoint", cut_once)
    with pytest.raises(KeyboardInterrupt):
        run(tiny_toolbox(), ngen=3, checkpoint=ckpt, checkpoint_seconds=3600)
    assert cut == [3] and load_checkpoint(ckpt)["gen"] == 3


def _verbose_run(toolbox, **kwargs):
    random.seed(0)
    s = toolbox.settings.params
    pop = toolbox.population(n=s.population_size)
    return ea_evorl(pop, toolbox, s.cxpb, s.mutpb, 3, verbose=True, seed=11, **kwargs)


def test_a_verbose_run_stopped_with_a_cut_logbook_prints_each_row_once(tiny_toolbox, tmp_path,
                                                                       monkeypatch, capsys):
    """Stopped just after generation 2's row went in (before it was printed): the resumed
    run prints on from there, so the two runs' lines are the uninterrupted run's."""
    ckpt = tmp_path / "c.pkl"
    _verbose_run(tiny_toolbox())
    whole = capsys.readouterr().out
    with monkeypatch.context() as patch:
        patch.setattr(tools.Logbook, "record", _record_stopped_at(2))
        with pytest.raises(KeyboardInterrupt):
            _verbose_run(tiny_toolbox(), checkpoint=ckpt, checkpoint_seconds=3600)
    first = capsys.readouterr().out
    _verbose_run(tiny_toolbox(), checkpoint=ckpt, resume=True)
    resumed = capsys.readouterr().out
    lines = [ln for ln in (first + resumed).splitlines() if not ln.startswith(("interrupted",
                                                                                "resumed"))]
    assert lines == whole.splitlines()
