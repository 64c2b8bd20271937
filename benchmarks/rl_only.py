"""RL-only learners beside Stable-Baselines3, and QLearner under rewardless states.

Part 1: each of our learners alone on CartPole-v1, Acrobot-v1 and MountainCar-v0, and SB3's DQN
and PPO with matched networks and hyperparameters (the rl-baselines3-zoo settings where the zoo
has them; PPO on Acrobot/MountainCar uses the CartPole settings with gamma 0.99 on both sides),
measured side by side in one run. Every ``eval_every`` env steps training pauses and the
greedy policy plays ``eval_episodes`` episodes on a separate env (not timed); a method has
solved the task at the first evaluation whose mean return reaches the threshold. Reported: env
steps and episodes to that point, the final evaluation's return, training env-steps/s.

Part 2: QLearner alone (default settings: skip semantics, cells = the rewardless bins) on
CartPole-v0 at 0/10/30/50% rewardless states, greedy return on the true reward.

Full run: ``.venv/bin/python benchmarks/rl_only.py`` (about 1.5-2.5 hours on one core of the
2-core machine; SB3 DQN on MountainCar alone is ~4 minutes). DQN on CartPole is unstable from
seed to seed, so compare several: ``--seeds 0 1 2 3`` runs each and the ratios compare the
medians (a run that never solved counts as more than the budget). ``--quick``: tiny budgets, under
60 s, for checking that the script works; its figures mean nothing. The last line printed is
one JSON object with all figures.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import gymnasium as gym
import numpy as np

from evorl_deap.learners import DQNLearner, PPOLearner, QLearner, run_episode

THRESHOLD = {"CartPole-v0": 195.0, "CartPole-v1": 475.0, "Acrobot-v1": -100.0,
             "MountainCar-v0": -110.0}

#: rl-baselines3-zoo DQN settings: (ours, sb3 kwargs, total steps).
DQN_ZOO = {
    "CartPole-v1": dict(lr=2.3e-3, batch=64, buffer=100_000, starts=1000, gamma=0.99,
                        target=10, freq=256, grad=128, frac=0.16, eps=0.04, steps=50_000),
    "Acrobot-v1": dict(lr=6.3e-4, batch=128, buffer=50_000, starts=0, gamma=0.99, target=250,
                       freq=4, grad=4, frac=0.12, eps=0.1, steps=100_000),
    "MountainCar-v0": dict(lr=4e-3, batch=128, buffer=10_000, starts=1000, gamma=0.98,
                           target=600, freq=16, grad=8, frac=0.2, eps=0.07, steps=120_000),
}
PPO_ZOO = dict(n_envs=8, n_steps=32, batch=256, lam=0.8, epochs=20, lr=1e-3, clip=0.2)
PPO_GAMMA = {"CartPole-v1": 0.98, "Acrobot-v1": 0.99, "MountainCar-v0": 0.99}
PPO_STEPS = {"CartPole-v1": 100_000, "Acrobot-v1": 100_000, "MountainCar-v0": 100_000}
Q_STEPS = {"CartPole-v1": 500_000, "Acrobot-v1": 500_000, "MountainCar-v0": 500_000}


def ours_dqn(env_id, steps):
    z = DQN_ZOO[env_id]
    return DQNLearner(
        learning_rate=z["lr"], hidden=(256, 256), batch_size=z["batch"], buffer_size=z["buffer"],
        learning_starts=z["starts"], gamma=z["gamma"], target_update_interval=z["target"],
        train_freq=z["freq"], gradient_steps=z["grad"], epsilon_schedule="steps",
        epsilon_end=z["eps"], epsilon_decay_steps=int(z["frac"] * steps),
        weight_init="uniform",  # SB3's QNetwork keeps nn.Linear's initialisation
    )


def ours_ppo(env_id, steps):
    z = PPO_ZOO
    return PPOLearner(
        gamma=PPO_GAMMA[env_id], gae_lambda=z["lam"], learning_rate=z["lr"],
        n_steps=z["n_envs"] * z["n_steps"], batch_size=z["batch"], n_epochs=z["epochs"],
        clip_range=z["clip"], anneal_steps=steps,
    )


def greedy_score(env, policy, episodes, seed):
    """Mean return of ``policy(obs) -> action`` over ``episodes`` seeded episodes."""
    total = 0.0
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        done = False
        while not done:
            obs, r, term, trunc, _ = env.step(policy(obs))
            total += r
            done = term or trunc
    return total / episodes


class Tracker:
    """Evaluation checkpoints shared by both implementations (the eval time is not timed)."""

    def __init__(self, env_id, eval_every, eval_episodes):
        self.env_id = env_id
        self.eval_env = gym.make(env_id)
        self.eval_every = eval_every
        self.eval_episodes = eval_episodes
        self.next_eval = eval_every
        self.eval_time = 0.0
        self.solved_steps = None
        self.solved_episodes = None
        self.final = float("nan")

    def maybe_eval(self, steps, episodes, policy):
        if steps < self.next_eval:
            return
        while self.next_eval <= steps:
            self.next_eval += self.eval_every
        t = time.perf_counter()
        score = greedy_score(self.eval_env, policy, self.eval_episodes, 10_000)
        self.eval_time += time.perf_counter() - t
        self.final = score
        if self.solved_steps is None and score >= THRESHOLD[self.env_id]:
            self.solved_steps, self.solved_episodes = steps, episodes


def run_ours(env_id, cfg, steps, eval_every, eval_episodes, seed):
    env = gym.make(env_id)
    agent = cfg.build(env.observation_space, env.action_space, seed=seed, env_id=env_id)
    tr = Tracker(env_id, eval_every, eval_episodes)
    policy = _GreedyOurs(agent)
    done_steps = episodes = 0
    t0 = time.perf_counter()
    while done_steps < steps:
        s = run_episode(env, agent, seed=seed if episodes == 0 else None)
        done_steps += s.steps
        episodes += 1
        tr.maybe_eval(done_steps, episodes, policy)
    agent.finish()
    elapsed = time.perf_counter() - t0 - tr.eval_time
    if tr.next_eval - tr.eval_every < done_steps:
        tr.next_eval = done_steps
        tr.maybe_eval(done_steps, episodes, policy)
    return _result(tr, done_steps, episodes, elapsed)


class _GreedyOurs:
    def __init__(self, agent):
        self.agent = agent

    def __call__(self, obs):
        return self.agent.act(obs, explore=False)


class _GreedySB3:
    def __init__(self, model):
        self.model = model

    def __call__(self, obs):
        return int(self.model.predict(obs, deterministic=True)[0])


def _result(tr, steps, episodes, elapsed):
    return {"steps_to_solve": tr.solved_steps, "episodes_to_solve": tr.solved_episodes,
            "final_return": round(float(tr.final), 1), "steps": int(steps),
            "episodes": int(episodes), "steps_per_s": round(steps / max(elapsed, 1e-9), 1)}


def run_sb3(algo, env_id, steps, eval_every, eval_episodes, seed):
    import torch
    from stable_baselines3 import DQN, PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(1)
    tr = Tracker(env_id, eval_every, eval_episodes)

    class EvalCallback(BaseCallback):
        def _on_step(self) -> bool:
            eps = sum(len(e.get_episode_rewards()) for e in self.training_env.envs)
            tr.maybe_eval(self.num_timesteps, eps, _GreedySB3(self.model))
            return True

    if algo == "dqn":
        z = DQN_ZOO[env_id]
        venv = make_vec_env(env_id, n_envs=1, seed=seed)
        model = DQN("MlpPolicy", venv, learning_rate=z["lr"], batch_size=z["batch"],
                    buffer_size=z["buffer"], learning_starts=z["starts"], gamma=z["gamma"],
                    target_update_interval=z["target"], train_freq=z["freq"],
                    gradient_steps=z["grad"], exploration_fraction=z["frac"],
                    exploration_final_eps=z["eps"], policy_kwargs=dict(net_arch=[256, 256]),
                    seed=seed, device="cpu")
    else:
        z = PPO_ZOO
        venv = make_vec_env(env_id, n_envs=z["n_envs"], seed=seed)
        model = PPO("MlpPolicy", venv, n_steps=z["n_steps"], batch_size=z["batch"],
                    gae_lambda=z["lam"], gamma=PPO_GAMMA[env_id], n_epochs=z["epochs"],
                    ent_coef=0.0, learning_rate=_Linear(z["lr"]), clip_range=_Linear(z["clip"]),
                    seed=seed, device="cpu")
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, callback=EvalCallback())
    elapsed = time.perf_counter() - t0 - tr.eval_time
    episodes = sum(len(e.get_episode_rewards()) for e in venv.envs)
    if tr.next_eval - tr.eval_every < model.num_timesteps:
        tr.next_eval = model.num_timesteps
        tr.maybe_eval(model.num_timesteps, episodes, _GreedySB3(model))
    return _result(tr, model.num_timesteps, episodes, elapsed)


class _Linear:
    """SB3 schedule: ``value * progress_remaining`` (picklable, unlike a lambda)."""

    def __init__(self, value):
        self.value = value

    def __call__(self, progress_remaining):
        return self.value * progress_remaining


def _medians(runs, budget):
    """Medians over seeds; a run that never solved counts as needing more than ``budget``
    steps (the median is ``None`` when half or more never solved)."""
    unsolved = budget + 1
    steps = [r["steps_to_solve"] if r["steps_to_solve"] is not None else unsolved for r in runs]
    med = float(np.median(steps))
    return {"steps_to_solve": None if med >= unsolved else int(med),
            "solved_runs": sum(r["steps_to_solve"] is not None for r in runs),
            "final_return": round(float(np.median([r["final_return"] for r in runs])), 1),
            "steps_per_s": round(float(np.median([r["steps_per_s"] for r in runs])), 1)}


def run_rewardless(fraction, episodes, eval_every, eval_episodes, seed):
    try:
        from evorl_deap.envs import make_env

        env = make_env("CartPole-v0", rewardless=fraction, seed=seed)
        binning = env.binning
    except ImportError:  # the envs helper's wrapper not there yet
        sys.exit("evorl_deap.envs.make_env is required for the rewardless part")
    agent = QLearner().build(env.observation_space, env.action_space, seed=seed,
                             binning=binning)
    solved = None
    score = float("nan")
    for ep in range(1, episodes + 1):
        run_episode(env, agent, seed=seed if ep == 1 else None)
        if ep % eval_every == 0 or ep == episodes:
            score = float(np.mean([
                run_episode(env, agent, explore=False, learn=False, seed=10_000 + i).true_return
                for i in range(eval_episodes)]))
            if solved is None and score >= THRESHOLD["CartPole-v0"]:
                solved = ep
    return {"final_return": round(score, 1), "episodes_to_solve": solved}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="tiny budgets (< 60 s)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0],
                   help="each part runs every seed; ratios compare medians over seeds (default 0)")
    p.add_argument("--envs", nargs="+", default=["CartPole-v1", "Acrobot-v1", "MountainCar-v0"],
                   choices=["CartPole-v1", "Acrobot-v1", "MountainCar-v0"],
                   help="part 1's environments (default: all three)")
    p.add_argument("--algos", nargs="+", default=["q", "dqn", "ppo"], choices=["q", "dqn", "ppo"],
                   help="part 1's learners (default: all three)")
    p.add_argument("--no-rewardless", action="store_true", help="skip part 2")
    p.add_argument("--only-rewardless", action="store_true", help="skip part 1")
    args = p.parse_args(argv)
    quick = args.quick
    envs = args.envs
    results = {}
    rows = []
    for env_id in () if args.only_rewardless else envs:
        for algo in args.algos:
            if algo == "q":
                steps = 3000 if quick else Q_STEPS[env_id]
                impls = {"ours": QLearner()}
            elif algo == "dqn":
                steps = (600 if env_id != "CartPole-v1" else 2000) if quick else \
                    DQN_ZOO[env_id]["steps"]
                impls = {"ours": ours_dqn(env_id, steps), "sb3": "dqn"}
            else:
                steps = 3000 if quick else PPO_STEPS[env_id]
                impls = {"ours": ours_ppo(env_id, steps), "sb3": "ppo"}
            every = max(steps // 2, 1) if quick else max(steps // 20, 1000)
            n_eval = 2 if quick else 10
            for impl, cfg in impls.items():
                for seed in args.seeds:
                    if impl == "ours":
                        r = run_ours(env_id, cfg, steps, every, n_eval, seed)
                    else:
                        r = run_sb3(cfg, env_id, steps, every, n_eval, seed)
                    results[f"{algo}/{impl}/{env_id}/s{seed}"] = r
                    rows.append((algo, impl, env_id, seed, r))
                    print(f"{algo:4} {impl:5} {env_id:15} seed {seed} "
                          f"solve@steps={r['steps_to_solve']} episodes={r['episodes_to_solve']} "
                          f"final={r['final_return']} steps/s={r['steps_per_s']}", flush=True)
                results[f"{algo}/{impl}/{env_id}/median"] = _medians(
                    [results[f"{algo}/{impl}/{env_id}/s{seed}"] for seed in args.seeds], steps)
    ratios = {}
    for algo in [a for a in ("dqn", "ppo") if a in args.algos and not args.only_rewardless]:
        for env_id in envs:
            o = results[f"{algo}/ours/{env_id}/median"]
            s = results[f"{algo}/sb3/{env_id}/median"]
            ratios[f"{algo}/{env_id}/speed_ours_over_sb3"] = round(
                o["steps_per_s"] / s["steps_per_s"], 2)
            if o["steps_to_solve"] and s["steps_to_solve"]:
                ratios[f"{algo}/{env_id}/solve_steps_ours_over_sb3"] = round(
                    o["steps_to_solve"] / s["steps_to_solve"], 2)
    rewardless = {}
    for frac in () if args.no_rewardless else (0.0, 0.1, 0.3, 0.5):
        eps = 150 if quick else 10_000
        per_seed = {}
        for seed in args.seeds:
            r = run_rewardless(frac, eps, 75 if quick else 500, 5 if quick else 100, seed)
            per_seed[f"s{seed}"] = r
            print(f"QLearner CartPole-v0 rewardless={frac:.0%} seed {seed}: "
                  f"final={r['final_return']} solved@episodes={r['episodes_to_solve']}",
                  flush=True)
        finals = [r["final_return"] for r in per_seed.values()]
        rewardless[str(frac)] = {**per_seed, "mean_final": round(float(np.mean(finals)), 1),
                                 "solved_runs": sum(r["episodes_to_solve"] is not None
                                                    for r in per_seed.values())}
    print()
    print(f"{'algo':5} {'impl':5} {'env':15} {'seed':>4} {'solve steps':>11} {'solve eps':>9} "
          f"{'final':>8} {'steps/s':>9}")
    for algo, impl, env_id, seed, r in rows:
        print(f"{algo:5} {impl:5} {env_id:15} {seed:>4} {r['steps_to_solve']!s:>11} "
              f"{r['episodes_to_solve']!s:>9} {r['final_return']:>8} {r['steps_per_s']:>9}")
    for k, v in ratios.items():
        print(f"{k}: {v}")
    print(json.dumps({"quick": quick, "seeds": args.seeds, "runs": results, "ratios": ratios,
                      "q_rewardless_cartpole_v0": rewardless}))


if __name__ == "__main__":
    main()
