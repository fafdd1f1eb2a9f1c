#!/usr/bin/env python3
"""Time-to-solve of Stable-Baselines3 DQN with rl-zoo's hyperparameters (CartPole-v1, Acrobot-v1, MountainCar-v0, LunarLander-v3).

Same criterion as our learner's --until-solved: every --eval-every env steps (1000)
a greedy evaluation of 20 episodes; solved at the first whose mean return reaches
the env's threshold in Gymnasium's registry (475, -100, -110).
solved_at_s is training time only: wall-clock time from the start of `learn` minus
the time spent in the greedy evaluations (SB3 runs them on its training thread; ours
run beside training), so both sides are credited the same way. eval_s reports what
was taken out.

Usage:
    python3 -m venv .venv && .venv/bin/pip install stable-baselines3 gymnasium
    .venv/bin/python scripts/peers/sb3_dqn.py [--env cartpole|acrobot|mountaincar] --seeds 1 2 3 4 5 \
        [--threads 2] [--max-steps 100000] [--eval-every 1000]

Prints one JSON line per seed: solved_at_s, solved_at_env_steps (null if never), eval_s,
wall_s, and the learning curve (env steps, training seconds, greedy mean) of every
evaluation. --env also takes a Gymnasium id of the table (LunarLander-v3).
--max-seconds S: stop after S seconds of training time (evaluations excluded).
--collect N: SB3's collection alone (learning_starts past N, so it never trains):
one JSON line with its env steps per second.
"""
import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import BaseCallback

# rl-baselines3-zoo, hyperparams/dqn.yml (the "Tuned" entries), by Gymnasium id, with
# each env's threshold from Gymnasium's registry.
ZOO = {
    "CartPole-v1": dict(
        learning_rate=2.3e-3,
        batch_size=64,
        buffer_size=100000,
        learning_starts=1000,
        gamma=0.99,
        target_update_interval=10,
        train_freq=256,
        gradient_steps=128,
        exploration_fraction=0.16,
        exploration_final_eps=0.04,
        policy_kwargs=dict(net_arch=[256, 256]),
    ),
    "Acrobot-v1": dict(
        learning_rate=6.3e-4,
        batch_size=128,
        buffer_size=50000,
        learning_starts=0,
        gamma=0.99,
        target_update_interval=250,
        train_freq=4,
        gradient_steps=-1,
        exploration_fraction=0.12,
        exploration_final_eps=0.1,
        policy_kwargs=dict(net_arch=[256, 256]),
    ),
    "MountainCar-v0": dict(
        learning_rate=4e-3,
        batch_size=128,
        buffer_size=10000,
        learning_starts=1000,
        gamma=0.98,
        target_update_interval=600,
        train_freq=16,
        gradient_steps=8,
        exploration_fraction=0.2,
        exploration_final_eps=0.07,
        policy_kwargs=dict(net_arch=[256, 256]),
    ),
}
# rl-zoo lists LunarLander as LunarLander-v2 (the same env before Gymnasium 1.0's v3),
# with the hyperparameters of Acrobot-v1.
ZOO["LunarLander-v3"] = dict(ZOO["Acrobot-v1"])
# rl-zoo's n_timesteps: exploration_fraction is a fraction of it, so Acrobot and
# MountainCar runs of another length (--max-steps) still explore on rl-zoo's schedule.
# CartPole keeps the fraction of --max-steps its table in docs/benchmarks.md was
# measured with (exploration over 0.16 x 150000 steps, not rl-zoo's 0.16 x 50000).
ZOO_STEPS = {"Acrobot-v1": 100_000, "MountainCar-v0": 120_000, "LunarLander-v3": 100_000}
THRESHOLD = {"CartPole-v1": 475.0, "Acrobot-v1": -100.0, "MountainCar-v0": -110.0, "LunarLander-v3": 200.0}
IDS = {"cartpole": "CartPole-v1", "acrobot": "Acrobot-v1", "mountaincar": "MountainCar-v0"}
IDS.update({i: i for i in ZOO})


def greedy_mean(model, env_id, episodes, seed):
    env = gym.make(env_id)
    total = 0.0
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, term, trunc, _ = env.step(int(action))
            total += r
            done = term or trunc
    return total / episodes


class SolveCallback(BaseCallback):
    def __init__(self, env_id, every, episodes, threshold, seed, max_seconds=None):
        super().__init__()
        self.max_seconds = max_seconds
        self.env_id, self.every, self.episodes, self.threshold, self.seed = env_id, every, episodes, threshold, seed
        self.start = None
        self.solved = None
        self.k = 0
        self.eval_s = 0.0
        self.curve = []

    def _on_training_start(self):
        self.start = time.perf_counter()

    def _on_step(self):
        if self.num_timesteps % self.every != 0:
            return True
        self.k += 1
        t0 = time.perf_counter()
        mean = greedy_mean(self.model, self.env_id, self.episodes, 10_000 * self.seed + 100 * self.k)
        self.eval_s += time.perf_counter() - t0
        self.curve.append((self.num_timesteps, round(time.perf_counter() - self.start - self.eval_s, 3), mean))
        if mean >= self.threshold:
            self.solved = (time.perf_counter() - self.start - self.eval_s, self.num_timesteps, mean)
            return False
        # --max-seconds: training time only, as for the solve time.
        return self.max_seconds is None or time.perf_counter() - self.start - self.eval_s < self.max_seconds


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--env", choices=sorted(IDS), default="cartpole")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--max-steps", type=int, default=100_000)
    ap.add_argument("--eval-every", type=int, default=1000)
    ap.add_argument("--max-seconds", type=float, help="stop after this much training time (evaluations excluded)")
    ap.add_argument("--collect", type=int, metavar="N", help="measure collection alone over N env steps")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    env_id = IDS[args.env]
    if args.collect:
        zoo = dict(ZOO[env_id], learning_starts=args.collect + 1)
        model = DQN("MlpPolicy", env_id, seed=0, verbose=0, device="cpu", **zoo)
        t0 = time.perf_counter()
        model.learn(total_timesteps=args.collect)
        wall = time.perf_counter() - t0
        print(json.dumps({"peer": "sb3-dqn-rlzoo", "env": env_id, "mode": "collect", "env_steps": args.collect,
                          "wall_s": round(wall, 3), "env_steps_per_s": args.collect / wall}))
        return
    for seed in args.seeds:
        zoo = dict(ZOO[env_id])
        # exploration_fraction is of the total steps: keep rl-zoo's schedule whatever --max-steps is.
        zoo["exploration_fraction"] = min(1.0, zoo["exploration_fraction"] * ZOO_STEPS.get(env_id, args.max_steps) / args.max_steps)
        model = DQN("MlpPolicy", env_id, seed=seed, verbose=0, device="cpu", **zoo)
        cb = SolveCallback(env_id, args.eval_every, 20, THRESHOLD[env_id], seed, args.max_seconds)
        t0 = time.perf_counter()
        model.learn(total_timesteps=args.max_steps, callback=cb)
        out = {"peer": "sb3-dqn-rlzoo", "env": env_id, "seed": seed, "wall_s": round(time.perf_counter() - t0, 2),
               "eval_s": round(cb.eval_s, 2), "env_steps": int(model.num_timesteps),
               "solved_at_s": None, "solved_at_env_steps": None, "curve": cb.curve}
        if cb.solved:
            out.update(solved_at_s=round(cb.solved[0], 2), solved_at_env_steps=cb.solved[1])
        print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
