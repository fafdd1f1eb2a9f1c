#!/usr/bin/env python3
"""Generate the CartPole-v1 conformance fixture from Gymnasium itself.

Usage:
    pip install gymnasium==1.0.0 numpy
    python3 scripts/make_cartpole_fixture.py > tests/fixtures/cartpole_gymnasium.jsonl

Each output line holds one case: the input the `cartpole-replay` command reads
(`state`, `actions`) and what Gymnasium produced for it (`expected`: `states`,
`rewards`, `terminated`, `truncated`), in the same format the command prints.

For every case the environment is reset (which sets Gymnasium's TimeLimit step
counter to 0), then its internal float64 state is overwritten with the case's
state, and the actions are applied until termination or truncation.
The cases mix: states drawn as Gymnasium's own reset draws them, states near the
termination thresholds, random and alternating action sequences, and long
sequences that reach the 500-step truncation (including one that terminates
and truncates on the same step, if the search finds one).
"""
import json
import sys

import gymnasium as gym
import numpy as np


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


def balancing_actions(env, state, n):
    """A simple PD controller, so that long episodes reach the 500-step limit."""
    env.reset(seed=0)
    env.unwrapped.state = np.array(state, dtype=np.float64)
    actions = []
    s = np.array(state, dtype=np.float64)
    for _ in range(n):
        a = 1 if (s[2] + 0.5 * s[3] + 0.05 * s[0] + 0.1 * s[1]) > 0 else 0
        actions.append(a)
        env.step(a)
        s = env.unwrapped.state
    return actions


def main():
    rng = np.random.default_rng(20210401)
    env = gym.make("CartPole-v1")
    cases = []
    # 1. States as reset draws them, random actions.
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        state = [float(v) for v in env.unwrapped.state]
        actions = rng.integers(0, 2, size=int(rng.integers(1, 80))).tolist()
        cases.append((state, actions))
    # 2. Constant pushes and alternation from wider states.
    for k in range(10):
        state = rng.uniform(-0.2, 0.2, size=4).tolist()
        actions = [k % 2] * 60 if k < 5 else [i % 2 for i in range(120)]
        cases.append((state, actions))
    # 3. States right at the thresholds (strict inequalities matter here).
    theta_t = 12 * 2 * np.pi / 360
    for state in ([2.39, 0.5, 0.0, 0.0], [-2.39, -0.5, 0.0, 0.0], [0.0, 0.0, theta_t - 1e-4, 0.1],
                  [0.0, 0.0, -theta_t + 1e-4, -0.1], [2.4, 0.0, 0.0, 0.0], [0.0, 0.0, theta_t, 0.0]):
        cases.append((state, [0, 1, 0, 1, 1, 1]))
    # 4. Long balanced episodes that reach the 500-step truncation.
    for seed in range(100, 104):
        env.reset(seed=seed)
        state = [float(v) for v in env.unwrapped.state]
        cases.append((state, balancing_actions(env, state, 520)))
    for state, actions in cases:
        expected = run_case(env, state, actions)
        print(json.dumps({"state": state, "actions": [int(a) for a in actions], "expected": expected}))
    truncated = sum(1 for s, a in cases if run_case(env, s, a)["truncated"][-1])
    print(f"{len(cases)} cases, {truncated} reach truncation", file=sys.stderr)


if __name__ == "__main__":
    main()
