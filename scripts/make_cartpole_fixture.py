#!/usr/bin/env python3
"""Generate the CartPole-v1 conformance fixture from Gymnasium itself.

Usage:
    pip install gymnasium==1.4.0 numpy
    python3 scripts/make_cartpole_fixture.py > tests/fixtures/cartpole_gymnasium.jsonl
    python3 scripts/make_cartpole_fixture.py --seed 7 --random 200 --balancing 60 \
        --thresholds 40 --reset-base 5000 > /tmp/held_out.jsonl      # a held-out set, other draws

Each output line holds one case: the input the `cartpole-replay` command reads
(`state`, `actions`) and what Gymnasium produced for it (`expected`: `states`,
`rewards`, `terminated`, `truncated`), in the same format the command prints. The
test (`shared/tests/cartpole_replay.rs`) asserts exact equality: every float64 state
bit for bit, every reward and flag.

For every case the environment is reset (which sets Gymnasium's TimeLimit step
counter to 0), then its internal float64 state is overwritten with the case's
state, and the actions are applied until termination or truncation.
The cases mix:
  1. states as `reset(seed)` draws them, with random actions;
  2. random wider start states with constant pushes and alternation;
  3. hand-picked states on the termination thresholds;
  4. closed-loop balancing: a PD controller acting on Gymnasium's own state for the
     full 500 steps (truncation). Replayed open loop these are chaotic, so a one-bit
     difference anywhere grows until a flag differs;
  5. starts on, or within 1e-4 of, a threshold (x = ±2.4, theta = ±12°), moving
     outwards or inwards, so the strict comparisons decide the first steps.
"""
import argparse
import json
import math
import sys

import gymnasium as gym
import numpy as np

THETA_T = 12 * 2 * math.pi / 360
X_T = 2.4


def run_case(env, state, actions):
    env.reset(seed=0)
    env.unwrapped.state = np.array(state, dtype=np.float64)
    out = {"states": [], "rewards": [], "terminated": [], "truncated": []}
    for a in actions:
        _, reward, terminated, truncated, _ = env.step(int(a))
        out["states"].append([float(v) for v in env.unwrapped.state])
        out["rewards"].append(float(reward))
        out["terminated"].append(bool(terminated))
        out["truncated"].append(bool(truncated))
        if terminated or truncated:
            break
    return out


def balancing_actions(env, state, n, gains):
    """A PD controller acting on Gymnasium's state, so episodes reach the 500-step limit."""
    env.reset(seed=0)
    env.unwrapped.state = np.array(state, dtype=np.float64)
    k_th, k_thd, k_x, k_xd = gains
    actions = []
    s = np.array(state, dtype=np.float64)
    for _ in range(n):
        a = 1 if (k_th * s[2] + k_thd * s[3] + k_x * s[0] + k_xd * s[1]) > 0 else 0
        actions.append(a)
        _, _, terminated, truncated, _ = env.step(a)
        s = env.unwrapped.state
        if terminated or truncated:
            break
    return actions


def threshold_starts(rng, n):
    """States on or within 1e-4 of a termination threshold."""
    out = []
    for k in range(n):
        var = k % 4  # x high, x low, theta high, theta low
        offset = [0.0, rng.uniform(0.0, 1e-4), 1e-4, rng.uniform(0.0, 1e-6)][k // 4 % 4]
        s = rng.uniform(-0.02, 0.02, size=4).tolist()
        if var < 2:
            sign = 1.0 if var == 0 else -1.0
            s[0] = sign * (X_T - offset)
            # Half move outwards (terminate soon), half inwards.
            s[1] = sign * rng.uniform(0.0, 0.01) * (1 if k % 8 < 4 else -1)
        else:
            sign = 1.0 if var == 2 else -1.0
            s[2] = sign * (THETA_T - offset)
            s[3] = sign * rng.uniform(0.0, 0.01) * (1 if k % 8 < 4 else -1)
        out.append(s)
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seed", type=int, default=20210401, help="seed of the case draws")
    p.add_argument("--random", type=int, default=20, help="reset(seed) starts with random actions")
    p.add_argument("--balancing", type=int, default=50, help="closed-loop 500-step balancing cases")
    p.add_argument("--thresholds", type=int, default=24, help="starts on or within 1e-4 of a threshold")
    p.add_argument("--reset-base", type=int, default=0, help="first reset(seed) seed of the cases that use one")
    args = p.parse_args()

    rng = np.random.default_rng(args.seed)
    env = gym.make("CartPole-v1")
    cases = []
    # 1. States as reset draws them, random actions.
    for seed in range(args.random):
        env.reset(seed=args.reset_base + seed)
        state = [float(v) for v in env.unwrapped.state]
        actions = rng.integers(0, 2, size=int(rng.integers(1, 80))).tolist()
        cases.append((state, actions))
    # 2. Constant pushes and alternation from wider states.
    for k in range(10):
        state = rng.uniform(-0.2, 0.2, size=4).tolist()
        actions = [k % 2] * 60 if k < 5 else [i % 2 for i in range(120)]
        cases.append((state, actions))
    # 3. States right at the thresholds (strict inequalities matter here).
    for state in ([2.39, 0.5, 0.0, 0.0], [-2.39, -0.5, 0.0, 0.0], [0.0, 0.0, THETA_T - 1e-4, 0.1],
                  [0.0, 0.0, -THETA_T + 1e-4, -0.1], [X_T, 0.0, 0.0, 0.0], [0.0, 0.0, THETA_T, 0.0]):
        cases.append((state, [0, 1, 0, 1, 1, 1]))
    # 4. Closed-loop balancing for the full 500 steps, from reset draws and wider
    #    random starts, with varied controller gains.
    for k in range(args.balancing):
        if k % 2 == 0:
            env.reset(seed=args.reset_base + 100 + k)
            state = [float(v) for v in env.unwrapped.state]
        else:
            state = rng.uniform(-0.05, 0.05, size=4).tolist()
        gains = (1.0, rng.uniform(0.3, 0.7), rng.uniform(0.02, 0.08), rng.uniform(0.05, 0.15))
        actions = balancing_actions(env, state, 520, gains)
        cases.append((state, actions))
    # 5. Starts on or just inside a threshold.
    for state in threshold_starts(rng, args.thresholds):
        cases.append((state, rng.integers(0, 2, size=30).tolist()))

    full = 0
    for state, actions in cases:
        expected = run_case(env, state, actions)
        full += len(expected["states"]) == 500
        print(json.dumps({"state": state, "actions": [int(a) for a in actions], "expected": expected}))
    print(f"{len(cases)} cases, {full} run the full 500 steps", file=sys.stderr)


if __name__ == "__main__":
    main()
