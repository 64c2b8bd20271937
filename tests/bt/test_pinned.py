"""Seeded outcomes of the node code, pinned: generation, decisions and variation.

``pinned_nodes.json`` was recorded from the code before the node table replaced the per-file
node lists; every refactoring of :mod:`evorl_deap.bt` must leave these outcomes identical
(same trees from the same seeds, same decisions, same variation). Each case is one pset: its
trees from ``gen_bt`` for seeds 0-19, both faces' decisions on a fixed batch of observations,
a chain of ``mut_bt`` calls and one ``cx_bt`` per seed.

The ``runs`` are tiny seeded evolutions through the whole evaluation (both the batched and the
per-individual face): eQ and EA-only on the paper's three envs and FrozenLake, pinned exactly,
and DQN and PPO on CartPole, pinned to a relative tolerance of ``NET_RTOL`` (their gradient
steps may differ in float rounding between batched and per-sample network code).

Regenerate (only for a change that is meant to alter results) with
``python -m tests.bt.test_pinned`` from the repository root, and say why in the commit.
"""

from __future__ import annotations

import json
import random
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from deap import gp

from evorl_deap.bt import ALL_NODES, compile_bt, cx_bt, gen_bt, make_pset, mut_bt
from evorl_deap.evolution import evolve, make_toolbox

PINNED = Path(__file__).with_name("pinned_nodes.json")
ENV_IDS = ("CartPole-v0", "Acrobot-v1", "FrozenLake-v1")
RUN_ENV_IDS = ("CartPole-v0", "Acrobot-v1", "MountainCar-v0", "FrozenLake-v1")
#: Relative tolerance of the pinned DQN and PPO runs (eQ and EA-only runs are exact).
NET_RTOL = 1e-6
SEEDS = range(20)
HEIGHTS = ((1, 4), (2, 7))
N_OBS = 24
N_MUTATIONS = 4


def cases() -> dict[str, gp.PrimitiveSetTyped]:
    out = {}
    for env_id in ENV_IDS:
        env = gym.make(env_id)
        out[f"{env_id}/default"] = make_pset(env)
        out[f"{env_id}/all"] = make_pset(env, nodes=ALL_NODES)
    return out


def observations(pset, seed: int) -> np.ndarray:
    """A fixed batch: inside and just outside the ranges, some exactly on thresholds."""
    spec = pset.bt_spec
    rng = np.random.default_rng(seed)
    lo, hi = np.array(spec.ranges).T
    obs = rng.uniform(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo), size=(N_OBS, len(lo)))
    if spec.discrete_obs:
        return np.round(obs).astype(np.int64).reshape(-1)
    return obs.astype(np.float32)


def decisions(instinct, obs: np.ndarray) -> list[int]:
    batched = instinct.batch(obs)[0].tolist()
    scalar = [-1 if (a := instinct(row)) is None else a for row in obs]
    if scalar != batched:
        raise AssertionError(f"scalar {scalar} != batched {batched}")
    return batched


def record_case(pset) -> dict:
    out = {"trees": [], "decisions": [], "mutations": [], "crossovers": []}
    for seed in SEEDS:
        for min_, max_ in HEIGHTS:
            random.seed(seed)
            tree = gp.PrimitiveTree(gen_bt(pset, min_, max_))
            out["trees"].append(str(tree))
            thresholds = [n.value for n in tree if n.ret is float]
            obs = observations(pset, seed)
            if thresholds and obs.ndim == 2:  # exactly on (float32-rounded) thresholds
                obs[:4, :] = np.float32(thresholds[seed % len(thresholds)])
            out["decisions"].append(decisions(compile_bt(tree, pset), obs))
        random.seed(1000 + seed)
        ind = gp.PrimitiveTree.from_string(out["trees"][-1], pset)
        chain = []
        for _ in range(N_MUTATIONS):
            mut_bt(ind, pset, max_height=8)
            chain.append(str(ind))
        out["mutations"].append(chain)
        random.seed(seed + 1)
        b = gp.PrimitiveTree(gen_bt(pset, *HEIGHTS[-1]))
        a = gp.PrimitiveTree.from_string(out["trees"][-1], pset)
        random.seed(2000 + seed)
        cx_bt(a, b, max_height=8)
        out["crossovers"].append([str(a), str(b)])
    return out


def plain(value):
    """Logbook values as JSON-exact Python numbers (floats round-trip through ``repr``)."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in sorted(value.items())}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, (np.integer, int)) and not isinstance(value, bool):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return float(value)
    return value


RUNS = [(env_id, learner, batched) for env_id in RUN_ENV_IDS for learner in (None, "q")
        for batched in (True, False)]
NET_RUNS = [("CartPole-v0", learner, batched) for learner in ("dqn", "ppo")
            for batched in (True, False)]


def record_run(env_id: str, learner: str | None, batched: bool) -> dict:
    """A tiny seeded run with every node type: its logbook and best tree."""
    nodes = [n for n in ALL_NODES if learner or n != "learn"]
    toolbox = make_toolbox(env_id, learner=learner, seed=5, preset="paper", batched=batched,
                           population_size=6, infancy_episodes=2, eval_episodes=2,
                           rewardless=0.3, pset_kwargs={"nodes": nodes})
    try:
        _, logbook, hof = evolve(toolbox, ngen=3, verbose=False)
    finally:
        toolbox.close()
    chapters = {name: plain(list(chapter)) for name, chapter in logbook.chapters.items()}
    return {"logbook": plain([dict(row) for row in logbook]), "chapters": chapters,
            "best": str(hof[0])}


def run_name(env_id: str, learner: str | None, batched: bool) -> str:
    return f"{env_id}/{learner or 'ea'}/{'batched' if batched else 'single'}"


def record() -> dict:
    out = {name: record_case(pset) for name, pset in cases().items()}
    out["runs"] = {run_name(*run): record_run(*run) for run in RUNS + NET_RUNS}
    return out


def dump(data: dict) -> str:
    """JSON with one list item per line, so a changed outcome is a one-line diff."""
    lines = ["{"]
    for c, (name, case) in enumerate(data.items()):
        lines.append(f"{json.dumps(name)}: {{")
        for k, (key, items) in enumerate(case.items()):
            lines.append(f"{json.dumps(key)}: [" if isinstance(items, list)
                         else f"{json.dumps(key)}: {json.dumps(items)}"
                         + ("," if k + 1 < len(case) else ""))
            if isinstance(items, list):
                lines.append(",\n".join(json.dumps(item) for item in items))
                lines.append("]" + ("," if k + 1 < len(case) else ""))
        lines.append("}" + ("," if c + 1 < len(data) else ""))
    lines.append("}")
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def pinned() -> dict:
    return json.loads(PINNED.read_text())


@pytest.mark.parametrize("name", sorted(cases()))
def test_outcomes_equal_the_pinned_ones(pinned, name):
    got = record_case(cases()[name])
    want = pinned[name]
    for key in ("trees", "decisions", "mutations", "crossovers"):
        for k, (g, w) in enumerate(zip(got[key], want[key], strict=True)):
            assert g == w, f"{name} {key}[{k}]"


@pytest.mark.parametrize("run", RUNS, ids=[run_name(*r) for r in RUNS])
def test_runs_equal_the_pinned_ones(pinned, run):
    assert record_run(*run) == pinned["runs"][run_name(*run)]


def close(got, want, rtol: float, where: str = "") -> None:
    """``got == want`` with floats compared to relative tolerance ``rtol``."""
    if isinstance(want, dict):
        assert sorted(got) == sorted(want), where
        for k in want:
            close(got[k], want[k], rtol, f"{where}.{k}")
    elif isinstance(want, list):
        assert len(got) == len(want), where
        for k, (g, w) in enumerate(zip(got, want)):
            close(g, w, rtol, f"{where}[{k}]")
    elif isinstance(want, float) and not isinstance(want, bool):
        assert got == pytest.approx(want, rel=rtol, nan_ok=True), where
    else:
        assert got == want, where


@pytest.mark.parametrize("run", NET_RUNS, ids=[run_name(*r) for r in NET_RUNS])
def test_network_runs_equal_the_pinned_ones_to_a_tolerance(pinned, run):
    close(record_run(*run), pinned["runs"][run_name(*run)], NET_RTOL, run_name(*run))


def test_pinned_cases_cover_every_node_type(pinned):
    text = " ".join(t for name, case in pinned.items() if name != "runs" for t in case["trees"])
    for node in ALL_NODES:
        assert f"{node}(" in text or f" {node}" in text or f"({node}" in text, node


if __name__ == "__main__":
    PINNED.write_text(dump(record()))
    sys.stdout.write(f"wrote {PINNED}\n")
