#!/usr/bin/env python3
"""Plays greedy episodes of an exported zc-dqn policy in Gymnasium's own CartPole-v1.

    scripts/play_gymnasium.py POLICY [--episodes N] [--seed S] [--record FILE] [--record-steps M]

POLICY is what `learner export` wrote: a .safetensors file (read with numpy, the
forward pass done here) or a .onnx file (run by ONNX Runtime). torch is not needed.
Observations are stacked as the actor stacks them: Gymnasium's FrameStackObservation
with padding_type="reset" (the reset state repeated, oldest state first), flattened.
Episode i starts from env.reset(seed=S + i).

Prints one JSON object: policy, format, frames, episodes, mean_return, std_return,
returns. --record FILE also writes the first M (default 1000) stacked observations
played and the policy's Q-values for them, as JSON {"obs": [[...]], "q": [[...]]}.
"""
import argparse
import json
import sys

import gymnasium as gym
import numpy as np


def load_safetensors(path):
    from safetensors import safe_open

    with safe_open(path, framework="np") as f:
        meta = f.metadata() or {}
        tensors = {k: f.get_tensor(k) for k in f.keys()}
    layers = sorted({int(k.split(".")[0]) for k in tensors})
    weights = [(tensors[f"{i}.weight"].astype(np.float32), tensors[f"{i}.bias"].astype(np.float32)) for i in layers]
    dueling = meta.get("dueling") == "true"

    def q_values(obs):
        x = obs
        for k, (w, b) in enumerate(weights):
            x = x @ w.T + b
            if k + 1 < len(weights):
                x = np.maximum(x, 0.0)
        if dueling:
            v, a = x[:, :1], x[:, 1:]
            x = v + (a - a.mean(axis=1, keepdims=True))
        return x

    return meta, q_values


def load_onnx(path):
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    sess = ort.InferenceSession(path, sess_options=opts, providers=["CPUExecutionProvider"])
    meta = dict(sess.get_modelmeta().custom_metadata_map)

    def q_values(obs):
        return sess.run(["q"], {"obs": obs})[0]

    return meta, q_values


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("policy", help="policy.safetensors or policy.onnx from `learner export`")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--record", metavar="FILE", help="write stacked observations and Q-values as JSON")
    p.add_argument("--record-steps", type=int, default=1000, metavar="M")
    args = p.parse_args()
    if args.episodes < 1:
        p.error(f"invalid value {args.episodes} for --episodes: a whole number >= 1")
    fmt = "onnx" if args.policy.lower().endswith(".onnx") else "safetensors"
    try:
        meta, q_values = load_onnx(args.policy) if fmt == "onnx" else load_safetensors(args.policy)
    except Exception as e:  # the loaders' own errors say what is wrong with the file
        print(f"play_gymnasium.py: cannot load {args.policy} as {fmt}: {e}", file=sys.stderr)
        return 2
    if meta.get("format") != "zc-dqn-policy":
        print(f"play_gymnasium.py: {args.policy} has no zc-dqn-policy metadata (was it written by `learner export`?)",
              file=sys.stderr)
        return 2
    env_id, frames = meta.get("env_id", "CartPole-v1"), int(meta["frames"])
    env = gym.wrappers.FrameStackObservation(gym.make(env_id), stack_size=frames, padding_type="reset")
    returns, rec_obs, rec_q = [], [], []
    for i in range(args.episodes):
        obs, _ = env.reset(seed=args.seed + i)
        total, done = 0.0, False
        while not done:
            x = np.asarray(obs, dtype=np.float32).reshape(1, -1)
            q = q_values(x)
            if len(rec_obs) < args.record_steps:
                rec_obs.append(x[0].tolist())
                rec_q.append(np.asarray(q[0], dtype=np.float32).tolist())
            obs, reward, terminated, truncated, _ = env.step(int(np.argmax(q[0])))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    if args.record:
        with open(args.record, "w") as f:
            json.dump({"obs": rec_obs, "q": rec_q}, f)
    r = np.asarray(returns)
    print(json.dumps({
        "policy": args.policy, "format": fmt, "env_id": env_id, "frames": frames, "episodes": args.episodes,
        "mean_return": float(r.mean()), "std_return": float(r.std()), "returns": returns,
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
