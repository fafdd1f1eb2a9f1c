#!/usr/bin/env python3
"""The learner's train step in PyTorch, for comparison with `cargo bench -p learner`.

Same work as the Rust bench `train step ...`: sample 256 transitions uniformly from
a 5000-transition replay buffer, forward the target network on the next
observations (and, for DDQN, the online network too), forward the online network,
sum-of-squares TD loss, backward, clamp every gradient element to [-1, 1], one
RMSprop step (lr 0.01, PyTorch defaults otherwise).

Usage:
    python3 -m venv .venv && .venv/bin/pip install torch numpy
    .venv/bin/python scripts/bench_torch_train_step.py [--threads 2] [--seconds 5]

Prints one JSON line per case with the median time per step in microseconds.
"""
import argparse
import json
import statistics
import time

import torch
from torch import nn


def mlp(sizes):
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def bench(sizes, algo, seconds, batch=256, capacity=5000, gamma=0.99):
    torch.manual_seed(0)
    online, target = mlp(sizes), mlp(sizes)
    target.load_state_dict(online.state_dict())
    opt = torch.optim.RMSprop(online.parameters(), lr=0.01)
    d = sizes[0]
    obs = torch.randn(capacity, d) * 0.1
    next_obs = torch.randn(capacity, d) * 0.1
    actions = torch.randint(0, 2, (capacity, 1))
    rewards = torch.ones(capacity)
    dones = (torch.arange(capacity) % 200 == 199).float()

    def step():
        idx = torch.randint(0, capacity, (batch,))
        o, no, a, r, dn = obs[idx], next_obs[idx], actions[idx], rewards[idx], dones[idx]
        with torch.no_grad():
            q_next = target(no)
            if algo == "ddqn":
                best = online(no).argmax(1, keepdim=True)
                next_v = q_next.gather(1, best).squeeze(1)
            else:
                next_v = q_next.max(1).values
            y = r + gamma * (1.0 - dn) * next_v
        q = online(o).gather(1, a).squeeze(1)
        loss = ((q - y) ** 2).sum()
        opt.zero_grad()
        loss.backward()
        for p in online.parameters():
            p.grad.data.clamp_(-1, 1)
        opt.step()

    for _ in range(20):
        step()
    times = []
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        t0 = time.perf_counter()
        step()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e6, len(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=5.0)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    for name, sizes in [("original 16-5x200-2", [16, 200, 200, 200, 200, 200, 2]), ("small 4-2x64-2", [4, 64, 64, 2])]:
        for algo in ["dqn", "ddqn"]:
            us, n = bench(sizes, algo, args.seconds)
            print(json.dumps({"case": f"train step {algo} {name} batch 256", "median_us": round(us, 1),
                              "steps": n, "threads": args.threads, "torch": torch.__version__}), flush=True)


if __name__ == "__main__":
    main()
