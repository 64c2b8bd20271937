"""Every example in examples/ runs with --quick (each in its own temporary folder)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
MINE = ["quickstart.py", "compose_your_own_toolbox.py", "edqn_acrobot.py", "eppo_cartpole.py",
        "baselines.py"]


@pytest.mark.parametrize("name", MINE)
def test_example_runs_quick(name, tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONWARNINGS": "ignore"}
    done = subprocess.run([sys.executable, str(EXAMPLES / name), "--quick"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip()
    if name == "baselines.py":
        assert (tmp_path / "baselines.png").stat().st_size > 0
    if name == "quickstart.py":
        assert (tmp_path / "runs" / "quickstart" / "report" / "report.md").exists()
