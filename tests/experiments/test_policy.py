"""A run folder's best agent as a policy (evorl_deap/experiments/policy.py)."""

from __future__ import annotations

import numpy as np
import pytest

from evorl_deap.envs import make_env
from evorl_deap.experiments import folder as fs
from evorl_deap.experiments.policy import decision_grid, load_policy
from evorl_deap.experiments.runner import run_one

from .conftest import tiny


@pytest.fixture(scope="module")
def eq_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("eq")
    run_one(tiny(), folder, progress=False)
    return folder


def test_policy_follows_instinct_then_learner(eq_run):
    policy = load_policy(eq_run)
    assert policy.tree == (eq_run / fs.TREE).read_text().strip()
    env = make_env("CartPole-v0")
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        claim = policy.instinct(obs)
        expected = claim if claim is not None else policy.learner.act(obs, explore=False)
        assert policy(obs) == expected
        assert policy.decide(obs) == (expected, claim is not None)
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        if terminated or truncated:
            obs, _ = env.reset()
    env.close()


def test_rollout_is_seeded_and_renders(eq_run):
    policy = load_policy(eq_run)
    a = policy.rollout(2, seed=4)
    assert a == policy.rollout(2, seed=4)
    assert len(a["returns"]) == 2 and all(r >= 1 for r in a["returns"])
    pytest.importorskip("pygame", reason="rendering needs gymnasium[classic-control]")
    frames = policy.rollout(1, seed=4, render_mode="rgb_array", max_frames=3)["frames"]
    assert len(frames) == 3 and frames[0].ndim == 3


@pytest.mark.parametrize("kwargs, words", [
    ({"episodes": 0}, "episodes must be"),
    ({"render_mode": "ansi"}, "render_mode must be"),
])
def test_rollout_bad_input(eq_run, kwargs, words):
    with pytest.raises(ValueError, match=words):
        load_policy(eq_run).rollout(**kwargs)


def test_rl_only_policy_is_the_learner(tmp_path):
    run_one(tiny(method="q"), tmp_path, progress=False)
    policy = load_policy(tmp_path)
    assert policy.tree is None
    obs = np.zeros(4, dtype=np.float32)
    assert policy.decide(obs) == (policy.learner.act(obs, explore=False), False)


def test_ea_policy_has_no_learner(tmp_path):
    run_one(tiny(method="ea"), tmp_path, progress=False)
    policy = load_policy(tmp_path)
    assert policy.learner is None
    assert policy(np.zeros(4, dtype=np.float32)) in (0, 1)


def test_unfinished_run_does_not_load(tmp_path):
    fs.prepare_folder(tmp_path, tiny(), resume=False, force=False)
    fs.write_json(tmp_path / fs.CONFIG, {"run": tiny().to_dict()})
    with pytest.raises(fs.FolderError, match="no finished run"):
        load_policy(tmp_path)


def test_decision_grid_matches_scalar_ticks(eq_run):
    policy = load_policy(eq_run)
    fill = np.array([0.01, -0.02, 0.03, 0.04])
    xs, ys, decision = decision_grid(policy, (2, 3), ((-0.2, 0.2), (-3, 3)), fill, 9)
    for j in (0, 4, 8):
        for i in (0, 3, 8):
            obs = fill.astype(np.float32).copy()
            obs[2], obs[3] = xs[i], ys[j]
            claim = policy.instinct(obs)
            assert decision[j, i] == (-1 if claim is None else claim)


def test_predict_has_stable_baselines3s_shape(eq_run):
    policy = load_policy(eq_run)
    env = make_env("CartPole-v0")
    obs, _ = env.reset(seed=1)
    batch = [obs]
    for _ in range(7):
        obs, *_ = env.step(policy(obs))
        batch.append(obs)
    env.close()
    batch = np.stack(batch)
    one, state = policy.predict(batch[0])
    assert one.shape == () and one.dtype == np.int64 and state is None
    actions, state = policy.predict(batch, state="kept", episode_start=np.zeros(8, bool))
    assert actions.shape == (8,) and state == "kept"
    assert actions.tolist() == [policy(o) for o in batch]


def test_predict_refuses_a_wrong_shape(eq_run):
    with pytest.raises(ValueError, match=r"observation must have shape \(4,\) .* got \(2, 2, 4\)"):
        load_policy(eq_run).predict(np.zeros((2, 2, 4)))


def test_stable_baselines3_evaluate_policy_runs_on_a_loaded_policy(eq_run):
    evaluation = pytest.importorskip("stable_baselines3.common.evaluation")
    policy = load_policy(eq_run)
    rewards, lengths = evaluation.evaluate_policy(
        policy, make_env("CartPole-v0"), n_eval_episodes=3, return_episode_rewards=True,
        warn=False)
    assert len(rewards) == 3 and rewards == [float(n) for n in lengths]  # CartPole: 1 per step


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_record_video_writes_a_film(eq_run, tmp_path, suffix):
    pytest.importorskip("moviepy", reason="videos need the video extra")
    pytest.importorskip("pygame", reason="rendering needs gymnasium[classic-control]")
    policy = load_policy(eq_run)
    result = policy.record_video(tmp_path / f"out{suffix}", episodes=2, seed=4)
    assert result["returns"] == policy.rollout(2, seed=4)["returns"]
    head = (tmp_path / f"out{suffix}").read_bytes()[:12]
    assert head[:6] == b"GIF89a" if suffix == ".gif" else head[4:8] == b"ftyp"


def test_record_video_refuses_other_formats(eq_run, tmp_path):
    with pytest.raises(ValueError, match=r"must end in \.mp4 or \.gif; got .*out\.avi"):
        load_policy(eq_run).record_video(tmp_path / "out.avi")


@pytest.mark.parametrize("width", [8, 15, 100.5, True, "64"])
def test_record_video_refuses_a_bad_width(eq_run, tmp_path, width):
    with pytest.raises(ValueError, match=r"width must be an integer >= 16 or None"):
        load_policy(eq_run).record_video(tmp_path / "out.gif", width=width)
    assert not (tmp_path / "out.gif").exists()
