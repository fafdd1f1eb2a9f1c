#!/usr/bin/env python3
"""Time-to-solve of Stable-Baselines3 DQN on CartPole-v1 with rl-zoo's hyperparameters.

Same criterion as our learner's --until-solved: every --eval-every env steps (1000)
a greedy evaluation of 20 episodes; solved at the first whose mean return is >= 475.
solved_at_s is training time only: wall-clock time from the start of `learn` minus
the time spent in the greedy evaluations (SB3 runs them on its training thread; ours
run beside training), so both sides are credited the same way. eval_s reports what
was taken out.

Usage:
    python3 -m venv .venv && .venv/bin/pip install stable-baselines3 gymnasium
    .venv/bin/python scripts/peers/sb3_dqn.py --seeds 1 2 3 4 5 [--threads 2] [--max-steps 100000] [--eval-every 1000]

Prints one JSON line per seed: solved_at_s, solved_at_env_steps (null if never), eval_s, wall_s.
"""
import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import BaseCallback

# rl-baselines3-zoo, hyperparams/dqn.yml, CartPole-v1.
ZOO = dict(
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
)


def greedy_mean(model, episodes, seed):
    env = gym.make("CartPole-v1")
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
    def __init__(self, every, episodes, threshold, seed):
        super().__init__()
        self.every, self.episodes, self.threshold, self.seed = every, episodes, threshold, seed
        self.start = None
        self.solved = None
        self.k = 0
        self.eval_s = 0.0

    def _on_training_start(self):
        self.start = time.perf_counter()

    def _on_step(self):
        if self.num_timesteps % self.every != 0:
            return True
        self.k += 1
        t0 = time.perf_counter()
        mean = greedy_mean(self.model, self.episodes, 10_000 * self.seed + 100 * self.k)
        self.eval_s += time.perf_counter() - t0
        if mean >= self.threshold:
            self.solved = (time.perf_counter() - self.start - self.eval_s, self.num_timesteps, mean)
            return False
        return True


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--max-steps", type=int, default=100_000)
    ap.add_argument("--eval-every", type=int, default=1000)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    for seed in args.seeds:
        model = DQN("MlpPolicy", "CartPole-v1", seed=seed, verbose=0, device="cpu", **ZOO)
        cb = SolveCallback(args.eval_every, 20, 475.0, seed)
        t0 = time.perf_counter()
        model.learn(total_timesteps=args.max_steps, callback=cb)
        out = {"peer": "sb3-dqn-rlzoo", "seed": seed, "wall_s": round(time.perf_counter() - t0, 2),
               "eval_s": round(cb.eval_s, 2), "env_steps": int(model.num_timesteps),
               "solved_at_s": None, "solved_at_env_steps": None}
        if cb.solved:
            out.update(solved_at_s=round(cb.solved[0], 2), solved_at_env_steps=cb.solved[1])
        print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
