"""Evo-RL from the command line beyond classic control: toy-text, box2d and a custom env
registered by module path, for each Evo-RL method, two generations each, report included."""

from __future__ import annotations

import importlib.util
import json

import gymnasium as gym
import pytest

from evorl_deap.cli import main
from evorl_deap.experiments import folder as fs
from tests.envs_beyond.gridworld import MODULE_ID

TINY = ["--population", "4", "--infancy", "1", "--eval-episodes", "2", "--budget", "8",
        "--generations", "1", "--workers", "1", "--quiet"]
NO_BOX2D = importlib.util.find_spec("Box2D") is None

#: The ids below registered without a time limit. Q-learning runs them under the library's
#: default episode cap; the network learners, which take a gradient step per env step, run
#: them with a shorter cap passed through ``--env-kwargs`` to keep the suite quick.
UNCAPPED = ("CliffWalking-v1", MODULE_ID)
SHORT_CAP = ["--env-kwargs", "max_episode_steps=100"]

ENVS = [
    pytest.param("FrozenLake-v1", [], id="FrozenLake-v1"),
    pytest.param("Taxi-v4" if "Taxi-v4" in gym.registry else "Taxi-v3", [], id="Taxi"),
    # No registered time limit: the default episode cap ends CliffWalking's episodes.
    pytest.param("CliffWalking-v1", [], id="CliffWalking-v1"),
    pytest.param("LunarLander-v3", [], id="LunarLander-v3", marks=pytest.mark.skipif(
        NO_BOX2D, reason="LunarLander-v3 needs Box2D: pip install 'evorl-deap[box2d]'")),
    pytest.param(MODULE_ID, ["--env-kwargs", "size=3"], id="GridWorld-by-module"),
    pytest.param(MODULE_ID, ["--env-kwargs", "size=3", "--env-kwargs", "one_dim=true"],
                 id="GridWorld-1-D-box"),
]


@pytest.mark.parametrize("method", ["eq", "edqn", "eppo"])
@pytest.mark.parametrize("env_id, extra", ENVS)
def test_two_generations_with_report(env_id, extra, method, tmp_path, capsys):
    out = tmp_path / "run"
    learner = []
    if method != "eq":  # a network learner: a small net, and a short cap where none is registered
        learner = ["--learner-kwargs", "hidden=[8]"]
        if env_id in UNCAPPED:
            extra = [*extra, *SHORT_CAP]
    argv = ["run", "--env", env_id, "--method", method, *extra, *TINY, "--out", str(out),
            *learner]
    code = main(argv)
    assert code == 0, capsys.readouterr().err
    summary = json.loads((out / fs.SUMMARY).read_text())
    assert (summary["env_id"], summary["method"], summary["generations"]) == (env_id, method, 2)
    report = out / "report"
    names = {p.name for p in report.iterdir()}
    safe = env_id.replace(":", "_")
    assert {"report.md", f"convergence_paper_{safe}.png", f"mask_{safe}.png",
            f"coverage_{safe}.png", f"tree_{safe}.txt"} <= names
    assert not [p for p in tmp_path.rglob(".report-*")]
    # The run folder recreates the same env: show rolls the agent out, report redraws.
    config = fs.read_config(out)
    expected = dict(a.split("=") for a in extra if "=" in a)
    assert config.env_kwargs == {k: json.loads(v) for k, v in expected.items()}
    assert main(["show", str(out), "--episodes", "1"]) == 0
    assert "roll-out returns:" in capsys.readouterr().out
    assert main(["report", str(out), "--out", str(tmp_path / "again")]) == 0
    assert (tmp_path / "again" / "report.md").read_text() == (report / "report.md").read_text()


def test_resume_recreates_the_custom_env(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["run", "--env", MODULE_ID, "--env-kwargs", "size=3", "--bins", "3", "--method",
            "eq", *TINY, "--out", str(out), "--no-report"]
    assert main(argv) == 0
    first = (out / fs.SUMMARY).read_text()
    assert main([*argv, "--resume"]) == 0
    assert (out / fs.SUMMARY).read_text() == first
    config = fs.read_config(out)
    assert (config.env_id, config.env_kwargs, config.bins) == (MODULE_ID, {"size": 3}, 3)
    # Other env kwargs are another run: the folder refuses it.
    other = [a if a != "size=3" else "size=4" for a in argv]
    capsys.readouterr()
    assert main([*other, "--resume"]) == 2
    assert "holds another run" in capsys.readouterr().err


def test_spawned_workers_import_the_env_module_and_match_the_serial_run():
    from evorl_deap import evolve, make_toolbox

    def run(workers, start_method=None):
        toolbox = make_toolbox(MODULE_ID, "q", 0.3, seed=3, population_size=4,
                               infancy_episodes=1, eval_episodes=2, workers=workers,
                               start_method=start_method, env_kwargs={"size": 3})
        try:
            pop, logbook, _ = evolve(toolbox, ngen=1, verbose=False)
        finally:
            toolbox.close()
        return [ind.fitness.values for ind in pop], [ind.learned["q"].tolist() for ind in pop]

    assert run(2, "spawn") == run(1)
