#!/usr/bin/env python3
"""A bare Gymnasium loop, what scripts/gym_bench.sh compares the Python actors with:
the vector env they step (gymnasium.make_vec, sync, SAME_STEP autoreset), random
actions, no transport, no policy.

  gym_bench.py ENV_ID ENVS STEPS

Prints one JSON line with its env steps per second.
"""

import json
import sys
import time

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    env_id, envs, steps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    vec = gym.make_vec(
        env_id, num_envs=envs, vectorization_mode="sync", vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP}
    )
    vec.reset(seed=0)
    # The actions drawn before the clock starts: the loop is the env's steps alone.
    n = int(vec.single_action_space.n)
    actions = np.random.default_rng(0).integers(0, n, size=(-(-steps // envs), envs))
    done, t0 = 0, time.perf_counter()
    for a in actions:
        vec.step(a)
        done += envs
    wall = time.perf_counter() - t0
    print(json.dumps({"env": env_id, "envs": envs, "env_steps": done, "wall_s": wall, "env_steps_per_s": done / wall}))


if __name__ == "__main__":
    main()
