#!/usr/bin/env python3
"""Generate an env's conformance fixture from Gymnasium itself (CartPole-v1, Acrobot-v1, MountainCar-v0).

Usage:
    pip install gymnasium==1.4.0 numpy          # or: PY=$(scripts/python_env.sh)
    python3 scripts/make_env_fixture.py --env acrobot > tests/fixtures/acrobot_gymnasium.jsonl
    python3 scripts/make_env_fixture.py --env mountaincar > tests/fixtures/mountaincar_gymnasium.jsonl
    python3 scripts/make_env_fixture.py --env cartpole > tests/fixtures/cartpole_gymnasium.jsonl
    python3 scripts/make_env_fixture.py --env acrobot --seed 7 --reset-base 5000 > /tmp/held_out.jsonl

Each output line holds one case: the input the `env-replay --env ID` command reads
(`state`: the env's internal float64 state; `actions`) and what Gymnasium produced for
it (`expected`: `states`, `rewards`, `terminated`, `truncated`, in the format the
command prints, plus `obs`: each step's float32 observation). Cases that start from
`reset(seed)` keep Gymnasium's own reset (no state written over it) and also hold
`reset_obs`, the observation reset returned. The tests (`shared/tests/env_replay.rs`)
assert exact equality of every float64 state, reward and flag.

For a case without a seed the environment is reset (which sets the TimeLimit counter
to 0), then its internal float64 state is overwritten with the case's state, and the
actions are applied until termination or truncation. CartPole's cases come from
scripts/make_cartpole_fixture.py (this script calls it).

Acrobot's cases: reset(seed) starts with random actions; random start states over the
whole state space (angles in [-pi, pi], velocities up to their bounds) with random
actions; long closed-loop runs (an energy-pumping controller on Gymnasium's own state,
some deliberately weakened so they run to the 500-step limit); and edge cases at the
angle wrap (theta at and just inside/outside +-pi, spun across it) and at the velocity
bounds (4 pi, 9 pi, and beyond them).

MountainCar's cases: reset(seed) starts with random actions (most run the 200 steps);
random start states with random actions; closed-loop runs (push in the direction of the
velocity, with varied delays) that reach the goal; and edge cases at the left wall
(position -1.2 moving left, so the velocity is zeroed) and at the goal (position 0.5
with velocity 0, just below, just above), and at the velocity clip (+-0.07).
"""
import argparse
import json
import math
import os
import sys

import gymnasium as gym
import numpy as np

IDS = {"cartpole": "CartPole-v1", "acrobot": "Acrobot-v1", "mountaincar": "MountainCar-v0"}


def floats(values):
    return [float(v) for v in values]


def run_case(env, state, actions, seed=None):
    """Applies `actions` from `state` (or from Gymnasium's reset(seed) when given)."""
    reset_obs, _ = env.reset(seed=0 if seed is None else seed)
    if seed is None:
        env.unwrapped.state = np.array(state, dtype=np.float64)
    else:
        assert floats(env.unwrapped.state) == state
    out = {"states": [], "rewards": [], "terminated": [], "truncated": [], "obs": []}
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(int(a))
        out["states"].append(floats(env.unwrapped.state))
        out["rewards"].append(float(reward))
        out["terminated"].append(bool(terminated))
        out["truncated"].append(bool(truncated))
        out["obs"].append(floats(obs))
        if terminated or truncated:
            break
    return out, floats(reset_obs)


def closed_loop(env, state, policy, n, seed=None):
    """Actions chosen by `policy` on Gymnasium's own state, until the episode ends."""
    env.reset(seed=0 if seed is None else seed)
    if seed is None:
        env.unwrapped.state = np.array(state, dtype=np.float64)
    actions = []
    for t in range(n):
        a = policy(np.array(env.unwrapped.state, dtype=np.float64), t)
        actions.append(int(a))
        _, _, terminated, truncated, _ = env.step(int(a))
        if terminated or truncated:
            break
    return actions


def acrobot_cases(env, rng, args):
    pi, v1, v2 = math.pi, 4 * math.pi, 9 * math.pi
    cases = []
    # 1. Gymnasium's own reset(seed) starts (float32-rounded), random actions.
    for k in range(args.random):
        seed = args.reset_base + k
        env.reset(seed=seed)
        actions = rng.integers(0, 3, size=int(rng.integers(1, 200))).tolist()
        cases.append((floats(env.unwrapped.state), actions, seed))
    # 2. Random start states over the whole space, random actions.
    for _ in range(args.random):
        state = [rng.uniform(-pi, pi), rng.uniform(-pi, pi), rng.uniform(-v1, v1), rng.uniform(-v2, v2)]
        cases.append((state, rng.integers(0, 3, size=int(rng.integers(20, 120))).tolist(), None))
    # 3. Long closed-loop runs: pump energy with the joint torque following dtheta1;
    #    with probability `slack` act at random instead (slack near 1 runs to 500 steps).
    for k in range(args.long):
        slack = [0.0, 0.3, 0.6, 0.9, 1.0][k % 5]
        gain = rng.uniform(0.5, 2.0)

        def pump(s, t, slack=slack, gain=gain):
            if rng.uniform() < slack:
                return int(rng.integers(0, 3))
            return 2 if gain * s[2] + 0.3 * s[3] > 0 else 0

        if k % 2 == 0:
            seed = args.reset_base + 1000 + k
            env.reset(seed=seed)
            state = floats(env.unwrapped.state)
            actions = closed_loop(env, state, pump, 520, seed=seed)
            cases.append((state, actions, seed))
        else:
            state = rng.uniform(-0.1, 0.1, size=4).tolist()
            cases.append((state, closed_loop(env, state, pump, 520), None))
    # 4. The angle wrap: at, just inside and just outside +-pi, and spun across it.
    for t1 in (pi, -pi, pi - 1e-12, -pi + 1e-12, pi + 1e-9, -pi - 1e-9, 3 * pi, 7.0):
        for d in (v1, -v1, 1.0, -1.0):
            cases.append(([t1, -t1 / 2, d, -d], rng.integers(0, 3, size=12).tolist(), None))
    # 5. The velocity bounds: at them, just inside, and beyond (the bound clips them).
    for d1, d2 in ((v1, v2), (-v1, -v2), (v1 - 1e-9, -v2 + 1e-9), (20.0, 40.0), (-20.0, -40.0), (0.0, v2), (v1, 0.0)):
        for a in range(3):
            cases.append(([0.3, -0.2, d1, d2], [a] * 8, None))
    return cases


def mountaincar_cases(env, rng, args):
    cases = []
    # 1. Gymnasium's own reset(seed) starts, random actions (most run the 200 steps).
    for k in range(args.random):
        seed = args.reset_base + k
        env.reset(seed=seed)
        cases.append((floats(env.unwrapped.state), rng.integers(0, 3, size=210).tolist(), seed))
    # 2. Random start states over the whole space, random actions.
    for _ in range(args.random):
        state = [rng.uniform(-1.2, 0.6), rng.uniform(-0.07, 0.07)]
        cases.append((state, rng.integers(0, 3, size=int(rng.integers(10, 210))).tolist(), None))
    # 3. Closed loop: push along the velocity (after a delay, some noise), reaching the goal.
    for k in range(args.long):
        delay, noise = int(rng.integers(0, 40)), [0.0, 0.1, 0.3][k % 3]

        def along(s, t, delay=delay, noise=noise):
            if t < delay or rng.uniform() < noise:
                return int(rng.integers(0, 3))
            return 2 if s[1] >= 0 else 0

        if k % 2 == 0:
            seed = args.reset_base + 1000 + k
            env.reset(seed=seed)
            state = floats(env.unwrapped.state)
            cases.append((state, closed_loop(env, state, along, 210, seed=seed), seed))
        else:
            state = [rng.uniform(-0.6, -0.4), 0.0]
            cases.append((state, closed_loop(env, state, along, 210), None))
    # 4. The left wall: at it and near it moving left (velocity zeroed), or leaving it.
    for p, v in ((-1.2, -0.07), (-1.2, 0.0), (-1.19, -0.02), (-1.2 + 1e-12, -1e-9), (-1.15, -0.07), (-1.2, 0.01)):
        for a in range(3):
            cases.append(([p, v], [a] * 6 + [2] * 6, None))
    # 5. The goal: at it with velocity 0, just below or above, moving either way.
    for p, v in ((0.5, 0.0), (0.5 - 1e-12, 0.0), (0.4999, 0.0001), (0.5, -1e-9), (0.49, 0.01), (0.5, 0.07), (0.45, -0.07)):
        for a in range(3):
            cases.append(([p, v], [a] * 5, None))
    # 6. The velocity clip at +-0.07, and the right edge of the track.
    for p, v in ((0.0, 0.07), (0.0, -0.07), (-0.5, 0.0699999), (0.59, 0.07), (0.6, 0.0)):
        cases.append(([p, v], [2, 2, 0, 0, 1], None))
    return cases


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", choices=sorted(IDS), required=True)
    p.add_argument("--seed", type=int, default=20210401, help="seed of the case draws")
    p.add_argument("--random", type=int, default=30, help="random-action cases of each kind")
    p.add_argument("--long", type=int, default=40, help="long closed-loop cases")
    p.add_argument("--reset-base", type=int, default=0, help="first reset(seed) seed of the cases that use one")
    args, rest = p.parse_known_args()
    if args.env == "cartpole":
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        import make_cartpole_fixture

        sys.argv = [sys.argv[0], "--seed", str(args.seed), "--reset-base", str(args.reset_base), *rest]
        return make_cartpole_fixture.main()
    if rest:
        p.error(f"unrecognized arguments: {' '.join(rest)}")

    rng = np.random.default_rng(args.seed)
    env = gym.make(IDS[args.env])
    cases = (acrobot_cases if args.env == "acrobot" else mountaincar_cases)(env, rng, args)
    counts = {"steps": 0, "terminated": 0, "truncated": 0}
    for state, actions, seed in cases:
        expected, reset_obs = run_case(env, state, actions, seed)
        counts["steps"] += len(expected["states"])
        counts["terminated"] += bool(expected["terminated"] and expected["terminated"][-1])
        counts["truncated"] += bool(expected["truncated"] and expected["truncated"][-1])
        line = {"state": state, "actions": [int(a) for a in actions], "expected": expected}
        if seed is not None:
            line["seed"], line["reset_obs"] = seed, reset_obs
        print(json.dumps(line))
    print(f"{IDS[args.env]}: {len(cases)} cases, {counts}", file=sys.stderr)


if __name__ == "__main__":
    main()
