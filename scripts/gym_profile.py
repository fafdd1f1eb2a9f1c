#!/usr/bin/env python3
"""Where a Python actor's time goes: act(), the envs' step and observe(), timed per
lockstep step of the actor's own loop (scripts/gym_actor.py's Envs) against a
collect-only learner (docs/gym.md, "What limits it"; docs/pixels.md).

  gym_profile.py ENV_ID ENVS [STEPS] [--epsilon E]
      (from the checkout, with the venv of scripts/python_env.sh; default 40000 steps;
      --epsilon 1: random actions, no forward pass, as a bare loop's)

Prints one line: microseconds per vector step of each part, and the share of the
loop the env's own step takes (what the actor keeps of a bare loop on a free core).
"""

import json
import os
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np

import zcdqn

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import gym_actor  # noqa: E402  (the actors' own envs: make_env, Envs, registrations)


def main():
    args = sys.argv[1:]
    epsilon = []
    if "--epsilon" in args:
        at = args.index("--epsilon")
        epsilon, args = ["--epsilon", args[at + 1]], args[:at] + args[at + 2 :]
    if len(args) not in (2, 3):
        sys.exit(__doc__)
    env_id, envs = args[0], int(args[1])
    steps = int(args[2]) if len(args) == 3 else 40_000
    spec = subprocess.check_output([sys.executable, "scripts/gym_actor.py", "--env", env_id, "--spec"], text=True)
    run_id = f"profile-{os.getpid()}-{time.time_ns()}"
    out = f"/tmp/zcdqn-{run_id}"
    os.makedirs(out)
    with open(f"{out}/spec.json", "w") as f:
        f.write(spec)
    learner = subprocess.Popen(
        ["target/release/learner", "train", "--run-id", run_id, "--out", f"{out}/run", "--quiet"]
        + ["--env-spec", f"{out}/spec.json", "--actors", "1", "--envs-per-actor", str(envs)]
        + ["--collect-only", "--env-steps", str(steps)] + epsilon,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        with zcdqn.Actor(run_id, 0, spec) as actor:
            parsed = json.loads(spec)
            make = lambda: gym_actor.make_env(gym, env_id, {}, parsed["time_limit"])  # noqa: E731
            vec = gym_actor.Envs(np, make, actor.envs, parsed)
            obs = vec.reset(actor.seed)
            t_act = t_step = t_observe = 0.0
            n = 0
            while True:
                t0 = time.perf_counter()
                actions = actor.act(obs)
                t1 = time.perf_counter()
                if actions is None:
                    break
                next_obs, rewards, term, trunc, infos = vec.step(actions)
                t2 = time.perf_counter()
                actor.observe(obs, actions, rewards, term, trunc, next_obs, infos)
                t3 = time.perf_counter()
                t_act, t_step, t_observe, n = t_act + t1 - t0, t_step + t2 - t1, t_observe + t3 - t2, n + 1
                obs = next_obs
            report = actor.finish()
    finally:
        learner.terminate()
        learner.wait()
    us = lambda t: round(t / max(n, 1) * 1e6, 1)
    total = t_act + t_step + t_observe
    print(
        json.dumps(
            {
                "env": env_id,
                "envs": envs,
                "env_steps": n * envs,
                "act_us": us(t_act),
                "blocked_us": us(report["blocked_s"]),
                "env_step_us": us(t_step),
                "observe_us": us(t_observe),
                "env_share": round(t_step / total, 3),
            }
        )
    )


if __name__ == "__main__":
    main()
