"""The ``evorl-deap`` command (evorl_deap/cli/): runs, reports, and one-line errors."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from evorl_deap.cli import main
from evorl_deap.cli.output import GridBar
from evorl_deap.evolution.checkpoint import load_checkpoint
from evorl_deap.experiments import folder as fs

TINY = ["--population", "4", "--infancy", "1", "--eval-episodes", "2", "--budget", "12",
        "--workers", "1", "--quiet"]


def run_cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "run"
    assert main(["run", *TINY, "--out", str(out)]) == 0
    return out


def test_run_writes_folder_and_report(finished_run):
    names = {p.name for p in finished_run.iterdir()}
    assert {fs.CONFIG, fs.SUMMARY, fs.LOGBOOK_CSV, fs.LOGBOOK_JSONL, fs.CHECKPOINT, fs.TREE,
            fs.TREE_PNG, fs.LEARNED, "report"} <= names
    summary = json.loads((finished_run / fs.SUMMARY).read_text())
    assert (summary["env_id"], summary["method"], summary["rewardless"]) == \
        ("CartPole-v0", "eq", 0.3)
    report = finished_run / "report"
    assert {"report.md", "table1.md", "table1.csv", "convergence_paper_CartPole-v0.png",
            "coverage_CartPole-v0.png", "mask_CartPole-v0.png"} <= {p.name for p in
                                                                   report.iterdir()}


def test_show_prints_summary_and_tree(finished_run, capsys):
    code, out, _ = run_cli(capsys, "show", finished_run, "--episodes", "2")
    assert code == 0
    tree = (finished_run / fs.TREE).read_text().strip()
    assert f"best instinct: {tree}" in out
    assert (finished_run / fs.TREE_RENDER).read_text().strip() in out
    assert "roll-out returns:" in out


def test_report_command(finished_run, tmp_path, capsys):
    code, out, _ = run_cli(capsys, "report", finished_run, "--out", tmp_path / "rep")
    assert code == 0
    assert str(tmp_path / "rep" / "report.md") in out
    assert (tmp_path / "rep" / "table1.csv").exists()
    assert not (tmp_path / "rep" / "table2.md").exists()
    code, out, _ = run_cli(capsys, "report", finished_run, "--out", tmp_path / "all",
                           "--complete", "paper")
    assert code == 0
    table2 = (tmp_path / "all" / "table2.md").read_text()
    assert "| paper | MountainCar-v0 | 30% | not run |" in table2


def test_force_replaces_and_resume_of_finished_is_a_no_op(finished_run, tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", *TINY, "--out", str(out), "--no-report"]) == 0
    before = (out / fs.SUMMARY).read_text()
    assert main(["run", *TINY, "--out", str(out), "--no-report", "--resume"]) == 0
    assert (out / fs.SUMMARY).read_text() == before
    assert main(["run", *TINY, "--seed", "4", "--out", str(out), "--no-report",
                 "--force"]) == 0
    assert json.loads((out / fs.SUMMARY).read_text())["seed"] == 4
    capsys.readouterr()


BAD = [
    (["run", "--env", "Nope-v0"], "unknown env id 'Nope-v0'"),
    (["run", "--method", "sarsa"], "argument --method: invalid choice"),
    (["run", "--frobnicate"], "unrecognized arguments: --frobnicate"),
    (["run", "--rewardless", "1.5"], "argument --rewardless: must be in [0, 1]"),
    (["run", "--rewardless", "-0.1"], "must be in [0, 1]"),
    (["run", "--rewardless", "lots"], "not a number"),
    (["run", "--budget", "100"], "cannot fit one generation"),
    (["run", "--budget", "0"], "argument --budget: must be >= 1"),
    (["run", "--population", "1", "--budget", "100"], "population must be an integer >= 2"),
    (["run", "--generations", "-2"], "--generations must be >= 0"),
    (["frobnicate"], "invalid choice: 'frobnicate'"),
    (["reproduce", "--scale", "0"], "argument --scale: must be in (0, 1]"),
    (["reproduce", "--envs", "Pong-v5"], "envs ['Pong-v5'] not in the grid"),
    (["reproduce", "--methods", "sarsa"], "invalid choice: 'sarsa'"),
    (["reproduce", "--fractions", "2"], "must be in [0, 1]"),
    (["reproduce", "--group-size", "0"], "argument --group-size: must be >= 1"),
    (["reproduce", "--scale", "0.00001"], "cannot fit one generation"),
    (["reproduce", "--spec", "/nonexistent/grid.json"], "cannot read grid spec"),
    (["report", "/nonexistent/run"], "no such run folder"),
    (["report", "/nonexistent/run", "--complete", "papr"], "complete must name presets"),
    (["show", "/nonexistent/run"], "not a run folder"),
]


@pytest.mark.parametrize("argv, words", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_is_one_line(argv, words, capsys):
    code, out, err = run_cli(capsys, *argv)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("evorl-deap: error: ")
    assert words in lines[0]
    assert "Traceback" not in err + out


def test_folder_of_another_run_is_refused_untouched(finished_run, capsys):
    before = {p.name: p.stat().st_mtime_ns for p in finished_run.iterdir()}
    for extra, words in ((["--seed", "9"], "holds another run"),
                         ([], "already holds a finished run")):
        code, _, err = run_cli(capsys, "run", *TINY, *extra, "--out", finished_run)
        assert code == 2 and len(err.strip().splitlines()) == 1 and words in err
    assert before == {p.name: p.stat().st_mtime_ns for p in finished_run.iterdir()}


def test_show_of_unfinished_run(tmp_path, capsys):
    from evorl_deap.experiments.spec import RunConfig

    fs.write_json(tmp_path / fs.CONFIG, {"run": RunConfig().to_dict()})
    code, _, err = run_cli(capsys, "show", tmp_path)
    assert code == 2 and "no finished run" in err and len(err.strip().splitlines()) == 1


def test_the_grid_bar_shows_the_runs_in_progress_and_redraws_itself(capsys):
    with GridBar({"a": 6000, "b": 6000, "c": 300}, redraw_seconds=0.02) as bar:
        for name, episodes in (("a", 300), ("b", 1200), ("a", 600)):
            bar.progress(name, episodes)
        assert bar.postfix() == "2 in progress: 1,800 of 12,000 training episodes"
        time.sleep(0.3)  # nothing but the bar's own redraws writes in the meantime
        assert "2 in progress: 1,800 of 12,000 training episodes" in capsys.readouterr().err
        bar.done("a", "finished")
        assert bar.postfix() == "1 in progress: 1,200 of 6,000 training episodes"
    out, err = capsys.readouterr()
    assert out == "a: finished\n" and "1/3" in err
    with GridBar({"a": 1}, enabled=False) as quiet:
        quiet.progress("a", 1)
        quiet.done("a", "finished")
    assert capsys.readouterr() == ("", "")


def test_reproduce_skips_finished_runs(tmp_path, capsys):
    argv = ["reproduce", "--envs", "CartPole-v0", "--methods", "eq", "q", "--fractions", "0",
            "0.3", "--trials", "1", "--scale", "0.0002", "--population", "4", "--infancy", "1",
            "--eval-episodes", "2", "--preset", "lineage", "--out", tmp_path / "grid",
            "--quiet"]
    code, out, _ = run_cli(capsys, *argv)
    assert code == 0
    assert "reproduce: 4 run, 0 skipped as finished" in out
    runs = sorted(p.name for p in (tmp_path / "grid").iterdir() if p.name != "report")
    # the paper's grid ends each run when solved, and the folder names say so
    assert runs == ["CartPole-v0-eq-r00-lineage-s0-stop", "CartPole-v0-eq-r30-lineage-s0-stop",
                    "CartPole-v0-q-r00-lineage-s0-stop", "CartPole-v0-q-r30-lineage-s0-stop"]
    assert fs.read_config(tmp_path / "grid" / runs[0]).stop_when_solved
    stamp = (tmp_path / "grid" / runs[0] / fs.SUMMARY).stat().st_mtime_ns
    code, out, _ = run_cli(capsys, *argv)
    assert code == 0
    assert "reproduce: 0 run, 4 skipped as finished" in out
    assert (tmp_path / "grid" / runs[0] / fs.SUMMARY).stat().st_mtime_ns == stamp
    assert (tmp_path / "grid" / "report" / "significance.csv").exists()
    # the README's `evorl-deap report runs/reproduce/* --out report`: the glob names report/
    code, out, err = run_cli(capsys, "report", *sorted((tmp_path / "grid").iterdir()),
                             "--out", tmp_path / "again")
    assert code == 0, err
    assert (tmp_path / "again" / "table1.csv").read_text() == \
        (tmp_path / "grid" / "report" / "table1.csv").read_text()
    code, _, err = run_cli(capsys, "report", tmp_path / "grid" / "report", "--out",
                           tmp_path / "none")
    assert code == 2 and "only reports" in err


def test_an_export_copied_under_a_new_grid_folder_is_never_rerun(tmp_path, capsys):
    # a grid moved to a fresh machine: only the committed compact files come along
    argv = ["reproduce", "--envs", "CartPole-v0", "--methods", "ea", "q", "--fractions", "0",
            "--trials", "2", "--scale", "0.0002", "--population", "4", "--infancy", "1",
            "--eval-episodes", "2", "--no-report", "--quiet"]
    assert run_cli(capsys, *argv, "--out", tmp_path / "grid")[0] == 0
    code, out, err = run_cli(capsys, "export", tmp_path / "grid", "--out", tmp_path / "kept")
    assert code == 0, err
    assert out.splitlines()[-1].startswith("export: 4 run folders written")
    kept = sorted((tmp_path / "kept").iterdir())
    assert len(kept) == 4
    assert not any(p.name in (fs.CHECKPOINT, fs.LEARNED) for k in kept for p in k.iterdir())
    assert run_cli(capsys, "export", tmp_path / "grid", "--out", tmp_path / "kept")[1] \
        .splitlines() == ["export: 0 run folders written to "
                          f"{tmp_path / 'kept'} (finished runs only; those already there "
                          "unchanged)"]
    q_run = next(k for k in kept if "-q-" in k.name)
    code, _, err = run_cli(capsys, "show", q_run, "--episodes", "1")
    assert code == 2 and "no learned state" in err and len(err.strip().splitlines()) == 1
    new = tmp_path / "elsewhere"
    shutil.copytree(tmp_path / "kept", new)
    code, out, _ = run_cli(capsys, *argv, "--out", new, "--status")
    assert code == 0 and "runs 4 finished, 0 running, 0 stopped, 0 left" in out
    code, out, _ = run_cli(capsys, *argv, "--out", new)
    assert code == 0 and "reproduce: 0 run, 4 skipped as finished" in out
    assert sorted(p.name for p in new.iterdir()) == [k.name for k in kept]
    assert all(fs.read_logbook(new / k.name) == fs.read_logbook(tmp_path / "grid" / k.name)
               for k in kept)


@pytest.mark.parametrize("out, message", [
    ("grid/compact", "is inside"),
    ("", "--out must name a path"),
])
def test_export_bad_destination_is_one_line(tmp_path, capsys, out, message):
    (tmp_path / "grid").mkdir()
    code, _, err = run_cli(capsys, "export", tmp_path / "grid",
                           "--out", tmp_path / out if out else "")
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1


def test_export_of_no_run_folder_is_one_line(tmp_path, capsys):
    code, _, err = run_cli(capsys, "export", tmp_path / "nothing", "--out", tmp_path / "k")
    assert code == 2 and "no such run folder" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "k").exists()


@pytest.fixture
def cli_process():
    """``start(argv)``: the command in a process group of its own, killed with its workers
    when the test ends, whether it passed or not (a failed wait must not leave a grid
    running)."""
    procs = []

    def start(argv):
        # faulthandler: SIGABRT makes a hung process print every thread's stack (_stopped).
        env = {**os.environ, "PYTHONWARNINGS": "ignore", "PYTHONFAULTHANDLER": "1"}
        # As a terminal starts a command: with Ctrl-C at its default. A suite run as a
        # shell's background job (without job control) has SIGINT ignored; the command would
        # inherit that, and Python keeps an inherited ignore, so Ctrl-C would do nothing.
        # A handled signal is reset to its default across exec, so one is installed here.
        old = signal.signal(signal.SIGINT, signal.default_int_handler)
        try:
            proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    env=env, start_new_session=True)
        finally:
            signal.signal(signal.SIGINT, old)
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()


def _stopped(proc, timeout: float) -> tuple[bytes, bytes]:
    """``proc.communicate(timeout)``; a process still running then is made to print its
    threads' stacks (SIGABRT under faulthandler) and the test fails showing them."""
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGABRT)
        time.sleep(2)  # the stacks are written; its workers would hold the pipe open
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        _, stderr = proc.communicate(timeout=30)
        pytest.fail(f"still running {timeout:g} s after the signal; its stacks:\n"
                    + stderr.decode(errors="replace")[-6000:])


def _rows(out) -> list[dict]:
    try:
        return fs.read_logbook(out)
    except fs.FolderError:
        return []


@pytest.mark.parametrize("stop", [
    signal.SIGINT,
    signal.SIGTERM])
def test_ctrl_c_or_sigterm_leaves_a_resumable_run(tmp_path, stop, cli_process):
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "evorl_deap", "run", "--population", "4", "--infancy", "1",
            "--eval-episodes", "2", "--budget", "40000", "--workers", "2", "--quiet",
            "--out", str(out)]
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    proc = cli_process(argv)
    deadline = time.monotonic() + 60
    while not (out / fs.CHECKPOINT).exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert (out / fs.CHECKPOINT).exists(), proc.communicate(timeout=5)
    # A few generations later: the checkpoint still holds generation 0 (it is written at most
    # every CHECKPOINT_SECONDS); stopping writes the last generation.
    while len(_rows(out)) < 3 and time.monotonic() < deadline:
        time.sleep(0.1)
    proc.send_signal(stop)
    stdout, stderr = _stopped(proc, 60)
    assert load_checkpoint(out / fs.CHECKPOINT)["gen"] >= _rows(out)[-1]["gen"] >= 2
    assert proc.returncode == 130, stderr.decode()
    text = stderr.decode()
    assert "Traceback" not in text
    assert "resumable" in text and "--resume" in text
    assert not fs.is_finished(out)
    assert fs.read_logbook(out)  # generations so far are on disk
    code = subprocess.run(argv[:-2] + ["--out", str(out)], capture_output=True, env=env,
                          timeout=60)
    assert code.returncode == 2 and b"pass --resume" in code.stderr


@pytest.mark.parametrize("module", ["evorl_deap", "evorl_deap.cli"])
def test_module_entry_point_help(module):
    done = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True,
                          timeout=60)
    assert done.returncode == 0
    assert done.stdout.startswith(b"usage: evorl-deap ")
    for command in (b"run", b"reproduce", b"report", b"show"):
        assert command in done.stdout


@pytest.mark.parametrize("name", ["out.mp4", "out.gif"])
def test_show_films_the_best_agent(finished_run, tmp_path, capsys, name):
    pytest.importorskip("moviepy", reason="videos need the video extra")
    pytest.importorskip("pygame", reason="rendering needs gymnasium[classic-control]")
    code, out, _ = run_cli(capsys, "show", finished_run, "--video", tmp_path / name)
    assert code == 0 and f"video: {tmp_path / name}" in out and "roll-out returns:" in out
    assert (tmp_path / name).stat().st_size > 0


@pytest.mark.parametrize("name", ["small.mp4", "small.gif"])
def test_show_films_at_the_width_asked(finished_run, tmp_path, capsys, name):
    pytest.importorskip("moviepy", reason="videos need the video extra")
    pytest.importorskip("pygame", reason="rendering needs gymnasium[classic-control]")
    from moviepy import VideoFileClip

    code, out, _ = run_cli(capsys, "show", finished_run, "--video", tmp_path / name,
                           "--video-width", "130")
    assert code == 0 and f"video: {tmp_path / name}" in out
    clip = VideoFileClip(str(tmp_path / name))
    try:
        # CartPole renders 600 x 400: the height scales to 86.7, the nearest even is 86.
        assert tuple(clip.size) == (130, 86)
    finally:
        clip.close()


@pytest.mark.parametrize("extra, message", [
    (["--video-width", "100"], "--video-width needs --video FILE"),
    (["--video", "out.gif", "--video-width", "8"], "--video-width must be >= 16 pixels; got 8"),
])
def test_show_video_width_is_checked(finished_run, tmp_path, capsys, extra, message):
    code, _, err = run_cli(capsys, "show", finished_run, *extra)
    assert code == 2 and message in err


def test_show_video_needs_a_film_format(finished_run, tmp_path, capsys):
    code, _, err = run_cli(capsys, "show", finished_run, "--video", tmp_path / "out.avi")
    assert code == 2 and "--video must name a .mp4 or .gif file" in err
    assert not (tmp_path / "out.avi").exists()


def test_run_logs_to_tensorboard(tmp_path, capsys):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    code, _, _ = run_cli(capsys, "run", *TINY, "--out", tmp_path / "run", "--no-report",
                         "--tensorboard", tmp_path / "tb")
    assert code == 0
    acc = EventAccumulator(str(tmp_path / "tb"))
    acc.Reload()
    rows = fs.read_logbook(tmp_path / "run")
    assert [e.value for e in acc.Scalars("fitness/max")] == \
        pytest.approx([r["fitness_max"] for r in rows])
    assert [e.step for e in acc.Scalars("progress/episodes")] == [r["gen"] for r in rows]


def test_env_and_learner_settings_are_parsed_safely_and_recorded(tmp_path, capsys):
    out = tmp_path / "fl"
    code, _, err = run_cli(
        capsys, "run", "--env", "FrozenLake-v1", "--method", "edqn", *TINY, "--out", out,
        "--env-kwargs", "is_slippery=false", "--env-kwargs", "map_name=4x4",
        "--env-kwargs", "max_episode_steps=20", "--bins", "16", "--obs-encoding", "one_hot",
        "--learner-kwargs", "hidden=(8,)", "--learner-kwargs", "learning_rate=1e-3",
        "--no-report")
    assert code == 0, err
    config = fs.read_config(out)
    assert config.env_kwargs == {"is_slippery": False, "map_name": "4x4",
                                 "max_episode_steps": 20}
    assert config.bins == 16
    assert config.learner_kwargs == {"hidden": [8], "learning_rate": 0.001,
                                     "obs_encoding": "one_hot"}
    code, out_text, _ = run_cli(capsys, "show", out)
    assert code == 0 and 'env_kwargs {"is_slippery": false' in out_text


@pytest.mark.parametrize("argv, words", [
    (["--env-kwargs", "is_slippery"], "expected KEY=VALUE"),
    (["--env-kwargs", "x=__import__('os')"], "unexpected keyword argument 'x'"),  # text only
    (["--bins", "4,x"], "expected an integer or integers"),
    (["--obs-encoding", "one_hot"], "--obs-encoding applies to the DQN and PPO methods"),
    (["--learner-kwargs", "hiddn=[8]"], r"unknown QLearner field(s) ['hiddn']"),
    (["--env", "no_such_module:X-v0"], "cannot import module 'no_such_module'"),
])
def test_bad_env_and_learner_settings_are_one_line_errors(argv, words, tmp_path, capsys):
    code, _, err = run_cli(capsys, "run", "--env", "FrozenLake-v1", *TINY, "--out",
                           tmp_path / "x", *argv)
    assert code == 2
    assert words in err and len(err.strip().splitlines()) == 1


def test_oversized_q_table_from_the_cli_names_bins(tmp_path, capsys):
    pytest.importorskip("Box2D", reason="LunarLander-v3 needs Box2D (the box2d extra)")
    code, _, err = run_cli(capsys, "run", "--env", "LunarLander-v3", "--bins", "6",
                           *TINY, "--out", tmp_path / "ll")
    assert code == 2 and "exceeds max_table_entries" in err and "bins=" in err


@pytest.mark.parametrize("fractions", [["0", "0.3"], ["0"], ["0", "0.3", "0.5"]])
def test_sigterm_stops_a_grid_and_its_workers_write_their_runs(tmp_path, fractions,
                                                               cli_process):
    """``reproduce --workers 2`` stopped by SIGTERM: each busy grid worker writes its run's
    last generation before it ends, an idle one (one run for two workers) ends quietly, a
    run queued for a worker is not started, no process of the command is left, and the
    command says how to continue (status 130)."""
    out = tmp_path / "grid"
    argv = [sys.executable, "-m", "evorl_deap", "reproduce", "--envs", "CartPole-v0",
            "--methods", "eq", "--fractions", *fractions, "--trials", "1", "--scale", "0.5",
            "--population", "4", "--infancy", "1", "--eval-episodes", "2", "--full-budget",
            "--workers", "2", "--no-report", "--quiet", "--out", str(out)]
    proc = cli_process(argv)
    deadline = time.monotonic() + 90
    folders = []
    while time.monotonic() < deadline:
        folders = [f for f in out.glob("CartPole-v0-eq-*") if len(_rows(f)) >= 3]
        if len(folders) == min(len(fractions), 2):
            break
        time.sleep(0.2)
    assert len(folders) == min(len(fractions), 2), proc.communicate(timeout=5)
    proc.send_signal(signal.SIGTERM)
    _, stderr = _stopped(proc, 90)
    assert proc.returncode == 130, stderr.decode()
    assert "Traceback" not in stderr.decode() and "rerun the same command" in stderr.decode()
    for folder in folders:
        assert not fs.is_finished(folder)
        assert load_checkpoint(folder / fs.CHECKPOINT)["gen"] >= _rows(folder)[-1]["gen"] >= 2
    deadline = time.monotonic() + 10
    while _alive(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(proc.pid), "a grid worker outlived the command"
    assert len([f for f in out.glob("CartPole-v0-eq-*") if _rows(f)]) == len(folders)


def _alive(group: int) -> bool:
    """Whether a process of the process group ``group`` is running (zombies do not count)."""
    pids = subprocess.run(["pgrep", "-g", str(group)], capture_output=True, text=True).stdout
    for pid in pids.split():
        with contextlib.suppress(OSError):
            if Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
                return True
    return False


@pytest.mark.parametrize("wrapped", [True, False])
def test_an_interrupt_compiled_code_hands_back_ends_as_ctrl_c(capsys, monkeypatch, wrapped):
    """A ``SystemError`` whose cause is a ``KeyboardInterrupt`` (how numba's dispatcher hands
    back a Ctrl-C in a user's compiled env) ends the command as Ctrl-C does: status 130, one
    line; any other ``SystemError`` is a bug and is raised."""
    from evorl_deap.cli import run as run_command

    def interrupted(args):
        error = SystemError("CPUDispatcher(<function step>) returned a result with an "
                            "exception set")
        if wrapped:
            error.__cause__ = KeyboardInterrupt()
        raise error

    monkeypatch.setattr(run_command, "command", interrupted)
    if not wrapped:
        with pytest.raises(SystemError):
            main(["run"])
        return
    code, _, err = run_cli(capsys, "run")
    assert code == 130 and err.strip() == "evorl-deap: interrupted"
