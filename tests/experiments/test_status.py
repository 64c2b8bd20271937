"""Grid status: finished, running, stopped and left runs, the time estimate, the run lock."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import socket

import pytest

from evorl_deap.cli import main
from evorl_deap.experiments import folder as fs
from evorl_deap.experiments.runner import Progress, run_one
from evorl_deap.experiments.status import (
    LOCK,
    check_not_running,
    format_seconds,
    grid_status,
    run_lock,
)

from .conftest import tiny


def _write_lock(folder, pid, started, episodes=0, host=None):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / LOCK).write_text(json.dumps({
        "pid": pid, "host": host or socket.gethostname(), "started": started,
        "episodes": episodes,
    }))


def _dead_pid() -> int:
    proc = mp.get_context("fork").Process(target=os._exit, args=(0,))
    proc.start()
    proc.join()
    return proc.pid


@pytest.fixture()
def grid(tmp_path, monkeypatch):
    """Four runs of one cell: one finished, one interrupted, one running, one left."""
    configs = [tiny(method="eq", seed=s, budget=20) for s in range(4)]
    run_one(configs[0], tmp_path / configs[0].name, progress=False)
    original = Progress.on_generation

    def stop_at_one(self, gen, population, logbook):
        original(self, gen, population, logbook)
        if gen == 1:
            raise KeyboardInterrupt

    monkeypatch.setattr(Progress, "on_generation", stop_at_one)
    for c in configs[1:3]:
        with pytest.raises(KeyboardInterrupt):
            run_one(c, tmp_path / c.name, progress=False)
    monkeypatch.setattr(Progress, "on_generation", original)
    # The third run's process is alive (this one) as far as its lock says: another pid that
    # exists, the parent of this test process.
    _write_lock(tmp_path / configs[2].name, os.getppid(), started=1000.0, episodes=0)
    return tmp_path, configs


def test_states_of_a_grid(grid):
    root, configs = grid
    status = grid_status(configs, root, now=1100.0)
    assert [r.state for r in status.runs] == ["finished", "stopped", "running", "left"]
    assert [r.episodes for r in status.runs] == [20, 8, 8, 0]
    assert [r.left for r in status.runs] == [0, 12, 12, 20]
    (cell,) = status.cells
    assert cell.state == "running"
    assert [cell.count(s) for s in ("finished", "running", "stopped", "left")] == [1, 1, 1, 1]


def _steps(row) -> int:
    return row["steps"] + row["eval_steps"]


def test_estimate_is_the_finished_runs_pace_per_step_times_the_steps_left(grid):
    """Seconds per env step of the finished run, times each unfinished run's episodes left at
    its own recent steps per episode (the run not begun: the finished run's average); the
    running run goes by its own pace (8 episodes in the 100 s since its lock: 12.5 s each)."""
    root, configs = grid
    status = grid_status(configs, root, now=1100.0)
    finished = fs.read_summary(root / configs[0].name)
    per_step = finished["wall_seconds"] / _steps(finished)
    recent = []
    for c in configs[1:3]:
        rows = fs.read_logbook(root / c.name)
        recent.append((_steps(rows[-1]) - _steps(rows[-2]))
                      / (rows[-1]["episodes"] - rows[-2]["episodes"]))
    assert [r.steps_per_episode for r in status.runs[1:3]] == pytest.approx(recent)
    assert status.runs[3].steps_per_episode is None
    average = _steps(finished) / 20
    want = per_step * (recent[0] * 12 + average * 20) + 12.5 * 12
    assert status.seconds_left == pytest.approx(want)
    assert status.unestimated == 0
    assert status.eta(workers=2) == pytest.approx(status.seconds_left / 2)


def _stopped_run(root, config, rows) -> None:
    """A stopped run folder whose logbook holds ``rows`` of ``(episodes, steps)``."""
    folder = root / config.name
    folder.mkdir(parents=True)
    (folder / fs.LOGBOOK_JSONL).write_text("".join(
        json.dumps({"episodes": e, "steps": st, "eval_steps": 0}) + "\n" for e, st in rows))


def test_a_run_whose_episodes_shortened_is_estimated_by_its_recent_steps(tmp_path):
    """Two stopped runs, one whose episodes fell from 200 steps to 10 (a collapsed learner):
    its steps left, and so its time, are those of its short episodes, not of its first ones;
    a finished run's steps per episode sets the pace of a run not begun."""
    done, long, short, fresh = (tiny(method="eq", seed=s, budget=20) for s in range(4))
    run_one(done, tmp_path / done.name, progress=False)
    summary = fs.read_summary(tmp_path / done.name)
    per_step = summary["wall_seconds"] / _steps(summary)
    _stopped_run(tmp_path, long, [(4, 800), (8, 1600)])
    _stopped_run(tmp_path, short, [(2, 400), (4, 800), (6, 820), (8, 840)])
    status = grid_status([done, long, short, fresh], tmp_path)
    assert [r.state for r in status.runs] == ["finished", "stopped", "stopped", "left"]
    assert [r.steps_per_episode for r in status.runs[1:]] == [200.0, 10.0, None]
    want = per_step * (200 * 12 + 10 * 12 + _steps(summary) / 20 * 20)
    assert status.seconds_left == pytest.approx(want)


def test_finished_runs_without_step_counts_pace_by_episode(grid):
    """Summaries written before step counts (or by code that keeps none) still give a pace:
    seconds per training episode."""
    root, configs = grid
    path = root / configs[0].name / fs.SUMMARY
    summary = json.loads(path.read_text())
    for key in ("steps", "eval_steps"):
        summary.pop(key)
    path.write_text(json.dumps(summary))
    status = grid_status(configs, root, now=1100.0)
    assert status.runs[0].steps_per_episode is None
    per_episode = summary["wall_seconds"] / 20
    assert status.seconds_left == pytest.approx(per_episode * (12 + 20) + 12.5 * 12)


def test_a_running_run_alone_is_estimated_from_its_own_pace(grid):
    root, configs = grid
    status = grid_status(configs[2:3], root, now=1100.0)  # no finished run of its kind
    # the running run did 8 episodes in 100 s since its lock: 12.5 s per episode
    assert status.seconds_left == pytest.approx(12.5 * 12)
    assert status.unestimated == 0


def test_where_none_has_finished_the_running_runs_pace_the_others(grid):
    root, configs = grid
    status = grid_status(configs[1:], root, now=1100.0)  # no finished run of its kind
    stopped, running, left = status.runs
    assert [r.state for r in status.runs] == ["stopped", "running", "left"]
    # 100 s over the running run's 8 episodes of its recent length, per env step
    per_step = 100.0 / (8 * running.steps_per_episode)
    expected = (12.5 * 12 + per_step * stopped.steps_per_episode * stopped.left
                + per_step * running.steps_per_episode * left.left)
    assert status.seconds_left == pytest.approx(expected)
    assert status.unestimated == 0
    assert "at least" not in "\n".join(status.lines())


def test_runs_finished_before_the_running_process_began_do_not_pace_the_others(grid):
    """A load that changed: the finished run's summary predates the running process (started
    at 1000), so the running run paces the stopped and the left run, as if none had finished;
    finished once the process ran (its summary written at 1050), it paces them again."""
    root, configs = grid
    summary = root / configs[0].name / fs.SUMMARY
    os.utime(summary, (900.0, 900.0))
    status = grid_status(configs, root, now=1100.0)
    assert status.runs[0].ended == 900.0 and status.runs[2].started == 1000.0
    assert status.seconds_left == pytest.approx(
        grid_status(configs[1:], root, now=1100.0).seconds_left)
    os.utime(summary, (1050.0, 1050.0))
    finished = fs.read_summary(root / configs[0].name)
    per_step = finished["wall_seconds"] / _steps(finished)
    stopped, running, left = grid_status(configs, root, now=1100.0).runs[1:]
    want = (per_step * (stopped.steps_per_episode * 12 + _steps(finished) / 20 * 20)
            + 12.5 * 12)
    assert grid_status(configs, root, now=1100.0).seconds_left == pytest.approx(want)
    # Nothing running: every finished run is the history to go by, however old.
    os.utime(summary, (900.0, 900.0))
    assert grid_status(configs[:2], root, now=1100.0).seconds_left == pytest.approx(
        per_step * stopped.steps_per_episode * 12)


def test_a_run_of_a_kind_nobody_has_run_has_no_estimate(grid):
    root, configs = grid
    other = tiny(method="q", seed=0, budget=20)  # no run of Q-learning has begun
    status = grid_status(configs[2:3] + [other], root, now=1100.0)
    assert status.seconds_left == pytest.approx(12.5 * 12)
    assert status.unestimated == 1
    assert "at least: 1 runs have no estimate yet" in "\n".join(status.lines())


def test_a_running_group_paces_a_run_not_begun_by_its_share_of_the_groups_time(grid):
    """Two members of one process share its 100 s: a run not begun costs 100 s over the 12
    episodes they trained in it, per episode (the members' own time left is the group's)."""
    root, configs = grid
    _write_lock(root / configs[1].name, os.getppid(), started=1000.0, episodes=4)
    status = grid_status(configs[1:], root, now=1100.0)
    first, second, left = status.runs
    assert [r.state for r in status.runs] == ["running", "running", "left"]
    trained = [r.episodes - r.episodes_at_start for r in (first, second)]
    assert trained == [4, 8]
    steps = sum(t * r.steps_per_episode for t, r in zip(trained, (first, second)))
    rate = steps / 12
    assert status.seconds_left == pytest.approx(25.0 * 12 + 100.0 / steps * rate * 20)


def test_a_running_run_is_paced_to_its_logbooks_last_write(grid):
    """The pace counts the episodes the logbook holds over the time until it was written, so
    a process paused since (SIGSTOP: its lock stays live) keeps its pace."""
    root, configs = grid
    logbook = root / configs[2].name / fs.LOGBOOK_JSONL
    os.utime(logbook, (1050.0, 1050.0))  # 8 episodes written 50 s after the lock
    for now in (1100.0, 5000.0):  # just after, and long after: paused since the write
        status = grid_status(configs[2:3], root, now=now)
        assert status.runs[0].state == "running"
        assert status.runs[0].seconds == pytest.approx(50.0)
        assert status.seconds_left == pytest.approx(50.0 / 8 * 12)
    os.utime(logbook, (900.0, 900.0))  # not written since the lock: the time since it
    assert grid_status(configs[2:3], root, now=1100.0).runs[0].seconds == pytest.approx(100.0)


def test_the_running_members_of_one_lockstep_group_count_its_time_once(grid):
    """Runs whose lock one process holds train together: the group's time left is that of its
    slowest member, not the sum over members."""
    root, configs = grid
    # The stopped run joins the running one's process, as a member that has done 4 episodes.
    _write_lock(root / configs[1].name, os.getppid(), started=1000.0, episodes=4)
    status = grid_status(configs[1:3], root, now=1100.0)
    assert [r.state for r in status.runs] == ["running", "running"]
    # 8 episodes done, 4 of them in the 100 s since the lock: 25 s per episode, 12 left each
    assert status.seconds_left == pytest.approx(25.0 * 12)
    assert status.unestimated == 0


def test_a_stale_lock_is_a_stopped_run(grid):
    root, configs = grid
    _write_lock(root / configs[2].name, _dead_pid(), started=1000.0)
    assert grid_status(configs, root).runs[2].state == "stopped"
    check_not_running(root / configs[2].name)  # no error: nobody runs it


def test_status_reads_only(grid):
    root, configs = grid
    before = sorted((p.relative_to(root), p.stat().st_mtime_ns) for p in root.rglob("*"))
    grid_status(configs, root)
    assert sorted((p.relative_to(root), p.stat().st_mtime_ns) for p in root.rglob("*")) == before


def test_a_live_lock_refuses_a_second_process(grid):
    root, configs = grid
    with pytest.raises(fs.FolderError, match="is being run by process"):
        run_one(configs[2], root / configs[2].name, resume=True, progress=False)
    with pytest.raises(fs.FolderError, match="is being run by process"):
        run_one(configs[2], root / configs[2].name, force=True, progress=False)
    assert len(fs.read_logbook(root / configs[2].name)) == 2  # nothing was touched


def test_lock_is_held_during_the_run_and_removed_after(tmp_path, monkeypatch):
    config = tiny()
    seen = []
    original = Progress.on_generation

    def look(self, gen, population, logbook):
        original(self, gen, population, logbook)
        seen.append(json.loads((tmp_path / LOCK).read_text())["pid"])

    monkeypatch.setattr(Progress, "on_generation", look)
    run_one(config, tmp_path, progress=False)
    assert seen and set(seen) == {os.getpid()}
    assert not (tmp_path / LOCK).exists()


def test_lock_goes_when_the_block_raises(tmp_path):
    with pytest.raises(RuntimeError), run_lock(tmp_path):
        assert (tmp_path / LOCK).exists()
        raise RuntimeError
    assert not (tmp_path / LOCK).exists()


def test_resumed_run_paces_by_its_last_session(grid):
    root, configs = grid
    summary = run_one(configs[1], root / configs[1].name, resume=True, progress=False)
    assert summary["session_episodes"] == 12
    status = grid_status(configs[:2], root)
    assert status.runs[1].episodes_at_start == 8


def test_a_grid_with_nothing_to_go_by_says_unknown(tmp_path):
    configs = [tiny(seed=s) for s in range(3)]
    text = "\n".join(grid_status(configs, tmp_path).lines())
    assert "3 runs in 1 cells: 0 cells finished" in text
    assert "estimated time left: unknown until a run of each kind" in text
    assert "0s" not in text


@pytest.mark.parametrize("seconds, text", [(9.4, "9s"), (760, "12m 40s"), (11100, "3h 05m")])
def test_format_seconds(seconds, text):
    assert format_seconds(seconds) == text


def test_cli_reproduce_status_runs_nothing(tmp_path, capsys):
    args = ["reproduce", "--scale", "0.0002", "--trials", "2", "--envs", "CartPole-v0",
            "--methods", "eq", "--fractions", "0", "--population", "4", "--infancy", "1",
            "--eval-episodes", "2", "--out", str(tmp_path), "--quiet", "--no-report"]
    assert main(args) == 0
    assert main(args + ["--status"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert any("2 runs in 1 cells: 1 cells finished" in line for line in out)
    before = sorted(p.stat().st_mtime_ns for p in tmp_path.rglob("*"))
    assert main(args + ["--status", "--trials", "3"]) == 0
    out = capsys.readouterr().out
    assert "1 left" in out and "estimated time left on 1 worker(s)" in out
    assert sorted(p.stat().st_mtime_ns for p in tmp_path.rglob("*")) == before
