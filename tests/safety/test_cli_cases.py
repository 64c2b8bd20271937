"""Every case of the safety issue through the command line: one line on stderr, exit 2,
nothing written before the inputs are checked, nothing of the user's lost."""

from __future__ import annotations

import json
import os
import shutil
import stat

import numpy as np
import pytest

from evorl_deap.cli import main
from evorl_deap.experiments import folder as fs
from evorl_deap.experiments.policy import load_policy
from evorl_deap.experiments.runner import run_one
from evorl_deap.experiments.spec import RunConfig, expand_grid, load_grid

from .payloads import Payload, forge_checkpoint
from .payloads import tree_payload as payload

TINY = ["--population", "4", "--infancy", "1", "--eval-episodes", "2", "--budget", "12",
        "--workers", "1", "--quiet"]
ROOT = os.geteuid() == 0


def forge(path, ran):
    forge_checkpoint(path, Payload(ran))


def one_line_error(capsys, *argv) -> str:
    """Run the CLI; assert exit 2 and exactly one line on stderr; return that line."""
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("evorl-deap: error: "), err
    return lines[0]


def snapshot(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("safety") / "run"
    old = os.umask(0o022)
    try:
        assert main(["run", *TINY, "--out", str(out)]) == 0
    finally:
        os.umask(old)
    return out


@pytest.fixture
def run_copy(finished, tmp_path):
    target = tmp_path / "run"
    shutil.copytree(finished, target)
    return target


def unfinished(folder):
    (folder / fs.SUMMARY).unlink()
    return folder


# --- code from files a user receives --------------------------------------------------------

@pytest.mark.parametrize("command", ["show", "report", "load_policy"])
def test_crafted_best_tree_runs_nothing(run_copy, tmp_path, capsys, command):
    ran = tmp_path / "code-ran"
    (run_copy / fs.TREE).write_text(payload(ran) + "\n")
    if command == "load_policy":
        with pytest.raises(ValueError, match=f"{run_copy / fs.TREE}: tree text: unexpected"):
            load_policy(run_copy)
    elif command == "show":
        line = one_line_error(capsys, "show", run_copy, "--episodes", "1")
        assert str(run_copy / fs.TREE) in line
    else:
        line = one_line_error(capsys, "report", run_copy, "--out", tmp_path / "rep")
        assert str(run_copy / fs.TREE) in line
        assert not (tmp_path / "rep").exists()
    assert not ran.exists()


def test_forged_checkpoint_on_resume_runs_nothing_and_writes_nothing(run_copy, tmp_path,
                                                                   capsys):
    ran = tmp_path / "code-ran"
    unfinished(run_copy)
    forge(run_copy / fs.CHECKPOINT, ran)
    before = snapshot(run_copy)
    line = one_line_error(capsys, "run", *TINY, "--out", run_copy, "--resume", "--no-report")
    assert str(run_copy / fs.CHECKPOINT) in line and "--trust-checkpoint" in line
    assert not ran.exists()
    assert snapshot(run_copy) == before


def test_forged_checkpoint_in_reproduce_is_refused_before_any_run(tmp_path, capsys):
    args = dict(scale=0.0002, trials=1, envs=["CartPole-v0"], methods=["eq", "q"],
                fractions=[0.3], population_size=4, infancy_episodes=1, eval_episodes=2)
    configs = expand_grid(load_grid(None), **args)
    root = tmp_path / "grid"
    first = root / configs[0].name
    run_one(configs[0], first, progress=False)
    unfinished(first)
    ran = tmp_path / "code-ran"
    forge(first / fs.CHECKPOINT, ran)
    before = snapshot(root)
    line = one_line_error(capsys, "reproduce", "--scale", "0.0002", "--trials", "1", "--envs",
                          "CartPole-v0", "--methods", "eq", "q", "--fractions", "0.3",
                          "--population", "4", "--infancy", "1", "--eval-episodes", "2",
                          "--out", root, "--quiet", "--no-report")
    assert str(first / fs.CHECKPOINT) in line and "--trust-checkpoint" in line
    assert not ran.exists()
    assert snapshot(root) == before  # the q run did not start either


def test_checkpoint_of_another_key_resumes_with_trust(run_copy, tmp_path, capsys,
                                                      monkeypatch):
    monkeypatch.setenv("EVORL_DEAP_KEY", str(tmp_path / "other-machine.key"))
    unfinished(run_copy)
    line = one_line_error(capsys, "run", *TINY, "--out", run_copy, "--resume", "--no-report")
    assert "not signed with this user's key" in line
    assert main(["run", *TINY, "--out", str(run_copy), "--resume", "--no-report",
                 "--trust-checkpoint"]) == 0
    assert fs.is_finished(run_copy)


# --- tracebacks where one line is due ------------------------------------------------------

def _npz_cases(path, case):
    if case == "truncated":
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])
    elif case == "empty":
        path.write_bytes(b"")
    elif case == "directory":
        path.unlink()
        path.mkdir()
    elif case == "random bytes":
        path.write_bytes(np.random.default_rng(0).bytes(512))
    elif case == "NaNs":
        with np.load(path) as data:
            state = {k: np.full_like(data[k], np.nan) if data[k].dtype.kind == "f" else data[k]
                     for k in data.files}
        np.savez(path, **state)
    elif case == "strings":
        with np.load(path) as data:
            state = {k: np.array(["x"] * data[k].size) for k in data.files}
        np.savez(path, **state)
    elif case == "wrong shape":
        with np.load(path) as data:
            state = {k: np.zeros((2, 2)) for k in data.files}
        np.savez(path, **state)


@pytest.mark.parametrize("case", ["truncated", "empty", "directory", "random bytes", "NaNs",
                                  "strings", "wrong shape"])
def test_bad_learned_state_file(run_copy, capsys, case):
    path = run_copy / fs.LEARNED
    _npz_cases(path, case)
    if case == "directory":
        path = path  # the folder itself is named in the message
    line = one_line_error(capsys, "show", run_copy, "--episodes", "1")
    assert str(path) in line
    assert "roll-out" not in capsys.readouterr().out


@pytest.mark.parametrize("key", ["solved", "final_best"])
@pytest.mark.parametrize("command", ["show", "report"])
def test_summary_without_a_key(run_copy, tmp_path, capsys, key, command):
    summary = json.loads((run_copy / fs.SUMMARY).read_text())
    del summary[key]
    (run_copy / fs.SUMMARY).write_text(json.dumps(summary))
    argv = ["show", run_copy] if command == "show" else ["report", run_copy, "--out",
                                                         tmp_path / "rep"]
    line = one_line_error(capsys, *argv)
    assert str(run_copy / fs.SUMMARY) in line and repr(key) in line
    assert not (tmp_path / "rep").exists()


def test_corrupt_logbook_names_its_file(run_copy, tmp_path, capsys):
    with open(run_copy / fs.LOGBOOK_JSONL, "a") as f:
        f.write('{"gen": 9, "episodes": \n')
    line = one_line_error(capsys, "report", run_copy, "--out", tmp_path / "rep")
    assert f"{run_copy / fs.LOGBOOK_JSONL} line" in line
    assert not (tmp_path / "rep").exists()


def _unwritable(tmp_path, case):
    """An output path of each kind that cannot be written."""
    if case == "/proc/x":
        return "/proc/evorl-deap-x"
    if case == "a file as parent":
        (tmp_path / "file").write_text("x")
        return tmp_path / "file" / "out"
    if case == "an existing file":
        (tmp_path / "file").write_text("x")
        return tmp_path / "file"
    parent = tmp_path / "ro"
    parent.mkdir()
    parent.chmod(0o555)
    return parent / "out" if case == "read-only parent" else parent


UNWRITABLE = ["/proc/x", "a file as parent", "an existing file", "read-only parent",
              "read-only folder"]


@pytest.mark.parametrize("case", UNWRITABLE)
@pytest.mark.parametrize("command", ["run", "report"])
def test_unwritable_output_is_one_line(finished, tmp_path, capsys, monkeypatch, case, command):
    out = _unwritable(tmp_path, case)
    if ROOT and case.startswith("read-only"):
        # root writes through mode 0555; the OS's answer for any other user is simulated
        real = os.access
        ro = str(tmp_path / "ro")
        monkeypatch.setattr(os, "access", lambda p, mode: (not (mode & os.W_OK and
                                                                str(p) == ro)
                                                           and real(p, mode)))
    if command == "run":
        line = one_line_error(capsys, "run", *TINY, "--out", out, "--no-report")
    else:
        line = one_line_error(capsys, "report", finished, "--out", out)
    assert str(out) in line
    assert not os.path.exists("/proc/evorl-deap-x")


def test_failed_start_leaves_nothing_that_blocks_a_rerun(tmp_path, capsys):
    out = tmp_path / "pend"
    argv = ["run", "--env", "Pendulum-v1", "--method", "q", "--out", out, "--quiet",
            "--no-report"]
    first = one_line_error(capsys, *argv)
    assert "Discrete" in first and not out.exists()
    assert one_line_error(capsys, *argv) == first  # the same error, not "pass --resume"


def test_failure_after_the_folder_was_made_removes_what_the_run_wrote(tmp_path, monkeypatch):
    from evorl_deap.experiments import families

    def broken(*args, **kwargs):
        raise RuntimeError("evaluation exploded")

    monkeypatch.setattr(families, "rl_only", broken)
    out = tmp_path / "q"
    with pytest.raises(RuntimeError):
        run_one(RunConfig(method="q", budget=12, population_size=4, infancy_episodes=1,
                          eval_episodes=2), out, progress=False)
    assert not out.exists()


# --- data at risk ---------------------------------------------------------------------------

def test_force_keeps_a_users_folder_that_is_not_a_run(tmp_path, capsys):
    out = tmp_path / "mine"
    (out / "report").mkdir(parents=True)
    (out / fs.CONFIG).write_text('{"my": "settings"}')
    (out / fs.SUMMARY).write_text('{"my": "summary"}')
    (out / "report" / "notes.md").write_text("my notes")
    before = snapshot(out)
    line = one_line_error(capsys, "run", *TINY, "--out", out, "--force", "--no-report")
    assert "not an evorl-deap run" in line
    assert snapshot(out) == before


def test_force_removes_only_the_runs_own_files(run_copy, capsys):
    (run_copy / "notes.md").write_text("mine")
    (run_copy / "report" / "notes.md").write_text("my report notes")
    (run_copy / "report" / "figure.png").write_bytes(b"my figure")
    old_report = {p.name for p in (run_copy / "report").iterdir()}
    assert main(["run", *TINY, "--out", str(run_copy), "--force", "--seed", "1",
                 "--no-report"]) == 0
    assert (run_copy / "notes.md").read_text() == "mine"
    assert (run_copy / "report" / "notes.md").read_text() == "my report notes"
    assert (run_copy / "report" / "figure.png").read_bytes() == b"my figure"
    left = {p.name for p in (run_copy / "report").iterdir()}
    assert left == {"notes.md", "figure.png"} and len(old_report) > 2
    assert fs.read_config(run_copy).seed == 1


def test_force_refuses_to_overwrite_a_users_file_with_a_run_name(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / fs.SUMMARY).write_text("my own summary")
    line = one_line_error(capsys, "run", *TINY, "--out", out, "--force", "--no-report")
    assert "summary.json" in line
    assert (out / fs.SUMMARY).read_text() == "my own summary"


def test_resume_without_checkpoint_refuses_and_keeps_the_logbook(run_copy, capsys):
    unfinished(run_copy)
    (run_copy / fs.CHECKPOINT).unlink()
    before = snapshot(run_copy)
    line = one_line_error(capsys, "run", *TINY, "--out", run_copy, "--resume", "--no-report")
    assert "no checkpoint.pkl" in line and "--force" in line
    assert snapshot(run_copy) == before


def test_resume_of_nothing_refuses(tmp_path, capsys):
    line = one_line_error(capsys, "run", *TINY, "--out", tmp_path / "new", "--resume")
    assert "nothing to resume" in line and not (tmp_path / "new").exists()


# --- smaller --------------------------------------------------------------------------------

def test_reached_then_fell_is_said(run_copy, capsys):
    summary = json.loads((run_copy / fs.SUMMARY).read_text())
    summary.update(final_best=193.86, solved=False, solved_at=7800, reward_threshold=195.0)
    (run_copy / fs.SUMMARY).write_text(json.dumps(summary))
    assert main(["show", str(run_copy)]) == 0
    out = capsys.readouterr().out
    assert "final best 193.86 (not solved: reached 195 at 7,800 episodes, then fell below)" \
        in out


def test_run_files_share_one_mode_that_follows_the_umask(finished):
    modes = {p.relative_to(finished).as_posix(): stat.S_IMODE(p.stat().st_mode)
             for p in finished.rglob("*") if p.is_file()}
    assert set(modes.values()) == {0o644}, modes


def test_report_checks_inputs_before_creating_out(tmp_path, capsys):
    line = one_line_error(capsys, "report", tmp_path / "missing", "--out", tmp_path / "rep")
    assert "no such run folder" in line and not (tmp_path / "rep").exists()


@pytest.mark.parametrize("argv", [
    ["run", *TINY, "--out", ""],
    ["report", "RUN", "--out", ""],
    ["reproduce", "--out", ""],
    ["reproduce", "--report", ""],
    ["show", ""],
])
def test_empty_paths_are_refused(finished, capsys, argv):
    argv = [str(finished) if a == "RUN" else a for a in argv]
    line = one_line_error(capsys, *argv)
    assert "empty string" in line


def test_resume_and_force_together_are_refused(run_copy, capsys):
    before = snapshot(run_copy)
    line = one_line_error(capsys, "run", *TINY, "--out", run_copy, "--resume", "--force")
    assert "--resume and --force exclude each other" in line
    assert snapshot(run_copy) == before


def test_show_prints_no_terminal_control_from_run_files(run_copy, capsys):
    (run_copy / fs.TREE_RENDER).write_text("selector\x1b[2J\x1b]0;owned\x07\n")
    summary = json.loads((run_copy / fs.SUMMARY).read_text())
    summary.update(name="run\x1b[31m", best_tree="a0\x1b[0m")
    (run_copy / fs.SUMMARY).write_text(json.dumps(summary))
    assert main(["show", str(run_copy)]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\x07" not in out and "selector?[2J" in out
