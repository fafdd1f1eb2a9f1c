#!/usr/bin/env python3
"""The original study's DQN, re-implemented in PyTorch, as a peer to time against.

The agent of ../shared/ORIGINAL_STUDY.md (the PyTorch DQN tutorial as the study
adapted it): the last 4 CartPole states stacked (16 inputs, the initial state repeated
at reset), five hidden layers of 200 with ReLU, 2 outputs; RMSprop (PyTorch defaults,
lr 0.01); loss = sum over the batch of squared TD errors; every gradient element
clamped to [-1, 1]; replay buffer of 5000, batch 256, one update per env step once
the buffer holds a batch; gamma 0.99; constant epsilon 0.09; target network copied
every 10 episodes; the 500-step truncation treated as terminal, as the study did.

Same solve criterion as our learner's --until-solved: every --eval-every env steps
(2500) a greedy evaluation of 20 episodes, solved at the first with mean return >= 475.
solved_at_s and s_per_update count training time only: the greedy evaluations (on
this thread) are timed and taken out, as ours run beside training.

Usage:
    python3 -m venv .venv && .venv/bin/pip install torch gymnasium numpy
    .venv/bin/python scripts/peers/original_torch.py --seeds 1 2 3 [--episodes 200] [--threads 2]

Prints one JSON line per seed: env_steps, updates, wall_s, s_per_update, solved_at_s,
solved_at_env_steps (null if never), eval_mean_return (greedy, 20 episodes, at the end).
"""
import argparse
import collections
import json
import random
import time

import gymnasium as gym
import numpy as np
import torch
from torch import nn

FRAMES, HIDDEN, LAYERS = 4, 200, 5
LR, GAMMA, BATCH, BUFFER, EPS, TARGET_EVERY = 0.01, 0.99, 256, 5000, 0.09, 10


def make_net():
    layers, width = [], 4 * FRAMES
    for _ in range(LAYERS):
        layers += [nn.Linear(width, HIDDEN), nn.ReLU()]
        width = HIDDEN
    layers.append(nn.Linear(width, 2))
    return nn.Sequential(*layers)


class Stack:
    def __init__(self):
        self.frames = collections.deque(maxlen=FRAMES)

    def reset(self, s):
        for _ in range(FRAMES):
            self.frames.append(s)
        return self.obs()

    def push(self, s):
        self.frames.append(s)
        return self.obs()

    def obs(self):
        return np.concatenate(self.frames).astype(np.float32)


def greedy_mean(net, episodes, seed):
    env = gym.make("CartPole-v1")
    total = 0.0
    for k in range(episodes):
        s, _ = env.reset(seed=seed + k)
        stack = Stack()
        obs = stack.reset(s)
        done = False
        while not done:
            with torch.no_grad():
                a = int(net(torch.from_numpy(obs)).argmax())
            s, r, term, trunc, _ = env.step(a)
            obs = stack.push(s)
            total += r
            done = term or trunc
    return total / episodes


def run(seed, episodes, max_steps, eval_every):
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    env = gym.make("CartPole-v1")
    online, target = make_net(), make_net()
    target.load_state_dict(online.state_dict())
    opt = torch.optim.RMSprop(online.parameters(), lr=LR)
    buf = collections.deque(maxlen=BUFFER)
    steps = updates = 0
    solved = None
    eval_s = 0.0
    t0 = time.perf_counter()
    for ep in range(episodes):
        s, _ = env.reset(seed=seed * 100_000 + ep)
        stack = Stack()
        obs = stack.reset(s)
        done = False
        while not done:
            if random.random() < EPS:
                a = random.randrange(2)
            else:
                with torch.no_grad():
                    a = int(online(torch.from_numpy(obs)).argmax())
            s, r, term, trunc, _ = env.step(a)
            nxt = stack.push(s)
            done = term or trunc
            # The study's bug, kept: truncation is terminal too.
            buf.append((obs, a, r, nxt, float(done)))
            obs = nxt
            steps += 1
            if len(buf) >= BATCH:
                o, a_, r_, n_, d_ = zip(*random.sample(buf, BATCH))
                o, n_ = torch.from_numpy(np.stack(o)), torch.from_numpy(np.stack(n_))
                a_ = torch.tensor(a_).unsqueeze(1)
                r_, d_ = torch.tensor(r_, dtype=torch.float32), torch.tensor(d_)
                q = online(o).gather(1, a_).squeeze(1)
                with torch.no_grad():
                    y = r_ + GAMMA * (1.0 - d_) * target(n_).max(1).values
                loss = ((q - y) ** 2).sum()
                opt.zero_grad()
                loss.backward()
                for p in online.parameters():
                    p.grad.data.clamp_(-1, 1)
                opt.step()
                updates += 1
            if eval_every and steps % eval_every == 0 and solved is None:
                e0 = time.perf_counter()
                passed = greedy_mean(online, 20, 10_000 * seed + steps) >= 475.0
                eval_s += time.perf_counter() - e0
                if passed:
                    solved = (time.perf_counter() - t0 - eval_s, steps)
            if steps >= max_steps:
                break
        if (ep + 1) % TARGET_EVERY == 0:
            target.load_state_dict(online.state_dict())
        if steps >= max_steps or solved is not None:
            break
    wall = time.perf_counter() - t0 - eval_s
    return {
        "peer": "original-torch", "seed": seed, "episodes": ep + 1, "env_steps": steps, "updates": updates,
        "wall_s": round(wall, 2), "eval_s": round(eval_s, 2), "s_per_update": wall / max(updates, 1),
        "solved_at_s": None if solved is None else round(solved[0], 2),
        "solved_at_env_steps": None if solved is None else solved[1],
        "eval_mean_return": greedy_mean(online, 20, 777_000 + seed),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--max-steps", type=int, default=150_000)
    ap.add_argument("--eval-every", type=int, default=2500)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    for seed in args.seeds:
        print(json.dumps(run(seed, args.episodes, args.max_steps, args.eval_every)), flush=True)


if __name__ == "__main__":
    main()
