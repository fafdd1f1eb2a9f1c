#!/usr/bin/env python3
"""The actor process for any Gymnasium env on the zc-dqn Rust learner.

  gym_actor.py --env ENV_ID --run-id ID --index I [--envs M] [--wait-for-learner=S]
  gym_actor.py --env ENV_ID --run-id ID --evaluate
  gym_actor.py --env ENV_ID --spec [--time-limit T]

Actor: joins run ID as actor I, steps M copies of the env (gymnasium.make_vec, M =
the run's --envs-per-actor) and hands the steps to the zcdqn package, which is the
Rust actor's own code: the epsilon-greedy policy on the learner's weights read in
shared memory, credit, the final batch. Prints its report (JSON) at exit.
--evaluate: plays the learner's greedy evaluations in the env (the evaluator process).
--spec: prints the env's spec (JSON, what `learner train --env-spec` reads), or one
line saying why the env cannot run (exit 2): its actions must be Discrete and its
observations a flat Box of at most zcdqn.MAX_OBS_DIM floats, and it needs a
max_episode_steps or --time-limit.
The env id may name a module to import first (Gymnasium's "module:Env-v0").
Needs the venv of scripts/python_env.sh (Gymnasium, the zcdqn package).
"""

import argparse
import importlib
import json
import signal
import sys

# What a spec's return range is, for the envs whose range is known (the range only
# scales plots): the others get [-T, T] widened to hold the threshold, T the time limit.
RETURN_RANGES = {
    "CartPole-v0": (0.0, 200.0),
    "CartPole-v1": (0.0, 500.0),
    "Acrobot-v1": (-500.0, 0.0),
    "MountainCar-v0": (-200.0, 0.0),
    # Unbounded below (fuel and shaping over 1 000 steps): wide enough for every
    # episode seen, the worst greedy evaluations of untrained policies near -1 100.
    "LunarLander-v3": (-2000.0, 350.0),
}


class Refused(Exception):
    """The env cannot run: one line for the user, exit 2."""


def fail(message, code=2):
    print(f"gym_actor.py: {message}", file=sys.stderr)
    sys.exit(code)


def imports():
    try:
        import gymnasium
        import numpy
    except ImportError as e:
        fail(f"{e.name} is not installed in {sys.executable}: make the venv with scripts/python_env.sh")
    try:
        import zcdqn
    except ImportError:
        fail(f"the zcdqn package is not installed in {sys.executable}: build it with scripts/python_env.sh")
    return gymnasium, numpy, zcdqn


def make_kwargs(time_limit):
    return {} if time_limit is None else {"max_episode_steps": time_limit}


def env_spec(gym, zcdqn, env_id, time_limit=None):
    """The run's spec of `env_id` (a dict), or Refused naming what does not fit."""
    from gymnasium import spaces

    module, _, name = env_id.rpartition(":")
    try:
        if module:
            importlib.import_module(module)
        registered = gym.spec(name)
    except gym.error.Error as e:
        raise Refused(f"unknown Gymnasium env id {env_id!r}: {e}") from None
    except ModuleNotFoundError as e:
        raise Refused(f"unknown Gymnasium env id {env_id!r}: no module {e.name}") from None
    try:
        env = gym.make(env_id, **make_kwargs(time_limit))
    except gym.error.DependencyNotInstalled as e:
        raise Refused(f"{env_id} needs a package that is not installed: {e}") from None
    acts, obs = env.action_space, env.observation_space
    env.close()
    if not isinstance(acts, spaces.Discrete) or int(acts.start) != 0:
        raise Refused(f"{env_id} has actions {acts}, expected Discrete(n) (DQN picks one of n actions)")
    if not isinstance(obs, spaces.Box) or len(obs.shape) != 1:
        raise Refused(f"{env_id} has observations {obs}, expected a flat Box of shape (n,)")
    if obs.shape[0] > zcdqn.MAX_OBS_DIM or acts.n > zcdqn.MAX_ACTIONS:
        raise Refused(
            f"{env_id} has observations of {obs.shape[0]} floats and {acts.n} actions, "
            f"expected at most {zcdqn.MAX_OBS_DIM} floats and {zcdqn.MAX_ACTIONS} actions"
        )
    limit = time_limit if time_limit is not None else registered.max_episode_steps
    if limit is None:
        raise Refused(f"{env_id} has no max_episode_steps: give --time-limit T (steps after which an episode is cut)")
    threshold = registered.reward_threshold
    lo, hi = RETURN_RANGES.get(env_id, (-float(limit), float(limit)))
    solved = float(threshold) if threshold is not None else hi
    spec = {
        "name": env_id.split(":")[-1][:64],
        "obs_dim": int(obs.shape[0]),
        "num_actions": int(acts.n),
        "time_limit": int(limit),
        "solved_return": solved,
        "return_range": [min(lo, solved), max(hi, solved)],
    }
    zcdqn.check_spec(json.dumps(spec))
    return spec


def make_envs(gym, env_id, envs, time_limit):
    """`envs` copies in one vector env that autoresets in the step an episode ends
    (SAME_STEP): next_obs is then the next episode's first observation and
    infos["final_obs"] the one the step reached."""
    from gymnasium.vector import AutoresetMode

    return gym.make_vec(
        env_id,
        num_envs=envs,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP},
        **make_kwargs(time_limit),
    )


def run_actor(gym, np, zcdqn, args, spec):
    stop = []
    # Ctrl-C and the launcher's SIGTERM: end the loop and send the final batch (the
    # package sees the signal too).
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stop.append(True))
    with zcdqn.Actor(
        args.run_id,
        args.index,
        json.dumps(spec),
        envs=args.envs,
        connect_timeout=args.connect_timeout,
        wait_for_learner=args.wait_for_learner,
    ) as actor:
        envs = make_envs(gym, args.env, actor.envs, args.time_limit)
        obs, _ = envs.reset(seed=actor.seed % 2**63)
        obs = np.asarray(obs, dtype=np.float32)
        while not stop:
            try:
                actions = actor.act(obs)
            except zcdqn.LearnerReplaced:
                # A resumed learner: this process goes on with fresh episodes.
                obs, _ = envs.reset(seed=actor.seed % 2**63)
                obs = np.asarray(obs, dtype=np.float32)
                continue
            if actions is None:
                break
            next_obs, rewards, terminated, truncated, infos = envs.step(actions)
            next_obs = np.asarray(next_obs, dtype=np.float32)
            actor.observe(obs, actions, rewards, terminated, truncated, next_obs, infos)
            obs = next_obs
        report = actor.finish()
    envs.close()
    print(json.dumps(report))


def run_evaluator(gym, zcdqn, args, spec):
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: None)
    env = gym.make(args.env, **make_kwargs(args.time_limit))
    report = zcdqn.serve_evaluations(args.run_id, json.dumps(spec), env, connect_timeout=args.connect_timeout)
    env.close()
    print(json.dumps(report))


def seconds(text):
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r} seconds, expected a positive number")
    return value


def main():
    p = argparse.ArgumentParser(
        prog="gym_actor.py",
        description=__doc__.split("\n\n")[0],
        usage=__doc__.split("\n\n")[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--env", required=True, help="Gymnasium env id (e.g. CartPole-v1, LunarLander-v3)")
    p.add_argument("--run-id", help="the learner's run id")
    p.add_argument("--index", type=int, default=0, help="this actor's index (0 <= I < the learner's --actors)")
    p.add_argument("--envs", type=int, help="envs stepped in lockstep; must be the run's --envs-per-actor")
    p.add_argument("--time-limit", type=int, help="steps after which an episode is cut (default: max_episode_steps)")
    p.add_argument("--connect-timeout", type=seconds, default=10.0, help="seconds to wait for the learner")
    p.add_argument("--wait-for-learner", type=seconds, help="seconds to wait for a returning learner")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--evaluate", action="store_true", help="be the run's evaluator process")
    mode.add_argument("--spec", action="store_true", help="print the env's spec as JSON and exit")
    args = p.parse_args()
    if args.time_limit is not None and args.time_limit < 1:
        fail(f"--time-limit {args.time_limit}, expected at least 1 step")
    gym, np, zcdqn = imports()
    try:
        spec = env_spec(gym, zcdqn, args.env, args.time_limit)
    except (Refused, ValueError) as e:
        fail(str(e))
    if args.spec:
        print(json.dumps(spec))
        return
    if args.run_id is None:
        fail("--run-id ID is needed (or --spec)")
    try:
        if args.evaluate:
            run_evaluator(gym, zcdqn, args, spec)
        else:
            run_actor(gym, np, zcdqn, args, spec)
    except zcdqn.RunError as e:
        fail(f"actor {args.index}: {e}", code=1)


if __name__ == "__main__":
    main()
