#!/usr/bin/env python3
"""The actor process for any Gymnasium env on the zc-dqn Rust learner.

  gym_actor.py --env ENV_ID --run-id ID --index I [--envs M] [--wait-for-learner=S]
  gym_actor.py --env ENV_ID --run-id ID --evaluate
  gym_actor.py --env ENV_ID --spec [--time-limit T] [--gym-kwargs JSON]

Actor: joins run ID as actor I, steps M copies of the env in lockstep (M = the run's
--envs-per-actor, autoreset in the step an episode ends, as Gymnasium's SAME_STEP) and
hands the steps to the zcdqn package, which is the Rust actor's own code: the
epsilon-greedy policy on the learner's weights read in shared memory, credit, the
final batch. Prints its report (JSON) at exit.
--evaluate: plays the learner's greedy evaluations in the env (the evaluator process).
--spec: prints the env's spec (JSON, what `learner train --env-spec` reads), or one
line saying why the env cannot run (exit 2): its actions must be Discrete and its
observations a Box of a vector (n,) or an image (H, W) or (H, W, C) of at most
zcdqn.MAX_OBS_BYTES bytes (floats travel as float32, uint8 and bool as bytes), and it
needs a max_episode_steps or --time-limit.
Envs by name: MinAtar/<Game>-v0|v1 (registered here, time limit 10000 steps unless
--time-limit), ALE/<Game>-v5 (the DQN preprocessing: no-op starts, frame skip 4 with
max-pooling, 84 x 84 grayscale; sticky actions as v5 sets them; 27000 steps, 108000
frames, unless --time-limit), and `module:Env-v0` (the module imported first).
--gym-kwargs JSON: keyword arguments for gymnasium.make(ENV_ID, **kwargs).
Needs the venv of scripts/python_env.sh (Gymnasium, the zcdqn package).
"""

import argparse
import contextlib
import importlib
import json
import logging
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
    # Rewards are never negative; the tops hold the best scores reported for them
    # (Young & Tian 2019's figures reach about 60 in Freeway and 300 in Space Invaders).
    "MinAtar/Asterix": (0.0, 200.0),
    "MinAtar/Breakout": (0.0, 200.0),
    "MinAtar/Freeway": (0.0, 100.0),
    "MinAtar/Seaquest": (0.0, 400.0),
    "MinAtar/SpaceInvaders": (0.0, 600.0),
    # Pong ends at 21 points either way; Breakout's two walls of bricks are 864 points.
    "ALE/Pong": (-21.0, 21.0),
    "ALE/Breakout": (0.0, 864.0),
}

# MinAtar registers no time limit: episodes a good policy could play forever are cut here.
MINATAR_TIME_LIMIT = 10_000
# ALE games: 27 000 agent steps of 4 frames, 108 000 frames (30 minutes at 60 Hz), the
# cap of ALE v5 and Dopamine (Machado et al. 2018 evaluate with 18 000 frames:
# --time-limit 4500).
ATARI_TIME_LIMIT = 27_000
ATARI_FRAME_SKIP = 4
ATARI_NOOP_MAX = 30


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


def family(name):
    """`minatar`, `atari` or `gym`: how an env of registered id `name` is made."""
    if name.startswith("MinAtar/"):
        return "minatar"
    if name.startswith("ALE/"):
        return "atari"
    return "gym"


def register(gym, env_id):
    """Imports what registers `env_id` (its `module:`, MinAtar's or the ALE's envs) and
    returns its registered id."""
    module, _, name = env_id.rpartition(":")
    try:
        if module:
            importlib.import_module(module)
        if family(name) == "minatar" and name not in gym.registry:
            with without_rendering_imports():
                import minatar.gym

            minatar.gym.register_envs()
        if family(name) == "atari":
            import ale_py

            gym.register_envs(ale_py)
    except ModuleNotFoundError as e:
        raise Refused(f"unknown Gymnasium env id {env_id!r}: no module {e.name} (scripts/python_env.sh installs minatar and ale-py)") from None
    return name


@contextlib.contextmanager
def without_rendering_imports():
    """MinAtar imports matplotlib and seaborn (and so SciPy and pandas) when it is
    imported, to draw the game, which an actor never does: 2.5 s of every process's
    start. Inside this block those imports fail at once, which MinAtar takes in its
    stride (rendering is then unavailable in this process), and the warning it logs
    about it is kept quiet."""
    blocked = [m for m in ("matplotlib", "seaborn") if m not in sys.modules]
    for m in blocked:
        sys.modules[m] = None
    root = logging.getLogger()
    handlers, disabled = list(root.handlers), root.manager.disable
    logging.disable(logging.WARNING)
    try:
        yield
    finally:
        logging.disable(disabled)
        # logging.warning() configures the root logger when it has no handler.
        root.handlers[:] = handlers
        for m in blocked:
            del sys.modules[m]


def time_limit_of(registered, time_limit):
    """The run's time limit: --time-limit, else the env's max_episode_steps, else the
    family's default (MinAtar's, ALE's), else None."""
    if time_limit is not None:
        return time_limit
    if registered.max_episode_steps is not None:
        return registered.max_episode_steps
    return {"minatar": MINATAR_TIME_LIMIT, "atari": ATARI_TIME_LIMIT}.get(family(registered.id))


def make_env(gym, env_id, kwargs, limit):
    """One env as the run steps it: gymnasium.make(env_id, **kwargs) with the time limit
    `limit`; an ALE game with the DQN preprocessing (the emulator's own cap set past the
    time limit, so an episode is cut exactly at it)."""
    name = register(gym, env_id)
    if family(name) == "atari":
        from gymnasium.wrappers import AtariPreprocessing, TimeLimit

        frames = ATARI_FRAME_SKIP * limit + ATARI_NOOP_MAX + ATARI_FRAME_SKIP
        env = gym.make(env_id, **{"frameskip": 1, "max_num_frames_per_episode": frames, **kwargs})
        env = AtariPreprocessing(
            env,
            noop_max=ATARI_NOOP_MAX,
            frame_skip=ATARI_FRAME_SKIP,
            screen_size=84,
            terminal_on_life_loss=False,
            grayscale_obs=True,
            grayscale_newaxis=True,
            scale_obs=False,
        )
        return TimeLimit(env, max_episode_steps=limit)
    return gym.make(env_id, **{"max_episode_steps": limit, **kwargs})


def obs_format(np, space):
    """(shape, dtype, high) of a Box observation as the run carries it: a vector (n,),
    or an image (H, W, C) (a 2-D Box gets C = 1); floats as f32, uint8 as u8 (high its
    Box's), bool as u8 of 0/1, other integers as f32; or Refused."""
    from gymnasium import spaces

    if not isinstance(space, spaces.Box) or len(space.shape) not in (1, 2, 3):
        raise Refused(f"observations {space}, expected a Box of shape (n,), (H, W) or (H, W, C)")
    shape = [int(d) for d in space.shape] + ([1] if len(space.shape) == 2 else [])
    dtype = np.dtype(space.dtype)
    if dtype == np.bool_:
        return shape, "u8", 1.0
    if dtype == np.uint8:
        high = float(np.max(space.high))
        if not high > 0:
            raise Refused(f"observations {space} whose high is {high}, expected a uint8 Box with a high above 0")
        return shape, "u8", high
    return shape, "f32", None


def env_spec(gym, np, zcdqn, env_id, time_limit=None, kwargs=None):
    """The run's spec of `env_id` (a dict), or Refused naming what does not fit."""
    from gymnasium import spaces

    kwargs = kwargs or {}
    name = register(gym, env_id)
    try:
        registered = gym.spec(name)
    except gym.error.Error as e:
        raise Refused(f"unknown Gymnasium env id {env_id!r}: {e}") from None
    limit = time_limit_of(registered, time_limit)
    if limit is None:
        raise Refused(f"{env_id} has no max_episode_steps: give --time-limit T (steps after which an episode is cut)")
    try:
        env = make_env(gym, env_id, kwargs, limit)
    except gym.error.DependencyNotInstalled as e:
        raise Refused(f"{env_id} needs a package that is not installed: {e}") from None
    except TypeError as e:
        raise Refused(f"--gym-kwargs {json.dumps(kwargs)}: {env_id} does not take them ({e})") from None
    acts, space = env.action_space, env.observation_space
    env.close()
    if not isinstance(acts, spaces.Discrete) or int(acts.start) != 0:
        raise Refused(f"{env_id} has actions {acts}, expected Discrete(n) (DQN picks one of n actions)")
    try:
        shape, dtype, high = obs_format(np, space)
    except Refused as e:
        raise Refused(f"{env_id} has {e}") from None
    values = int(np.prod(shape))
    size = values * (4 if dtype == "f32" else 1)
    if size > zcdqn.MAX_OBS_BYTES or acts.n > zcdqn.MAX_ACTIONS:
        raise Refused(
            f"{env_id} has observations of {values} {dtype} values ({size} bytes) and {acts.n} actions, "
            f"expected at most {zcdqn.MAX_OBS_BYTES} bytes and {zcdqn.MAX_ACTIONS} actions"
        )
    threshold = registered.reward_threshold
    game = name.rsplit("-", 1)[0]
    lo, hi = RETURN_RANGES.get(name, RETURN_RANGES.get(game, (-float(limit), float(limit))))
    solved = float(threshold) if threshold is not None else hi
    spec = {
        "name": name[:64],
        "obs_dim": values,
        "obs_shape": shape,
        "obs_dtype": dtype,
        "num_actions": int(acts.n),
        "time_limit": int(limit),
        "solved_return": solved,
        "return_range": [min(lo, solved), max(hi, solved)],
    }
    if high is not None:
        spec["obs_high"] = high
    zcdqn.check_spec(json.dumps(spec))
    return spec


class Envs:
    """M copies of the env stepped in lockstep, autoreset in the step an episode ends
    (Gymnasium's SAME_STEP): the step's observation is then the next episode's first
    and infos["final_obs"] the one the step reached. Stepped here rather than through
    gymnasium.vector: its per-step info merging costs about as much as a cheap env.
    Observations are written into two preallocated arrays of the run's type, used in
    turn, so the array a step returned stays as it was while the next is written. A
    bool Box (MinAtar's planes) is written through a bool view of the uint8 arrays
    (its bytes are the 0/1 the learner gets, with no conversion)."""

    def __init__(self, np, make, m, spec):
        dtype = np.float32 if spec["obs_dtype"] == "f32" else np.uint8
        shape = (m, *spec["obs_shape"])
        self.envs = [make() for _ in range(m)]
        self.bufs = [np.zeros(shape, dtype) for _ in range(2)]
        self.final = np.zeros(shape, dtype)
        # The arrays the envs' observations are written into: a bool view where the
        # env gives bools, its own shape where it gives (H, W) for (H, W, 1).
        space = self.envs[0].observation_space
        view = (lambda a: a.view(np.bool_)) if space.dtype == np.bool_ else (lambda a: a)
        if tuple(space.shape) != tuple(shape[1:]):
            view = (lambda v: lambda a: v(a).reshape((m, *space.shape)))(view)
        self.views = [view(b) for b in self.bufs]
        self.final_view = view(self.final)
        self.rewards = np.zeros(m, np.float64)
        self.terminated = np.zeros(m, np.bool_)
        self.truncated = np.zeros(m, np.bool_)
        self.k = 0

    def reset(self, seed):
        """Every env from `seed + i` (as gymnasium.make_vec seeds them), modulo 2**32:
        some envs seed NumPy's legacy RandomState (MinAtar), which takes no more."""
        obs = self.views[self.k]
        for i, env in enumerate(self.envs):
            obs[i] = env.reset(seed=(seed + i) % 2**32)[0]
        return self.bufs[self.k]

    def step(self, actions):
        self.k ^= 1
        obs, final = self.views[self.k], self.final_view
        rewards, terminated, truncated = [], [], []
        ended = False
        for i, (env, a) in enumerate(zip(self.envs, actions.tolist())):
            o, r, term, trunc, _ = env.step(a)
            rewards.append(r)
            terminated.append(term)
            truncated.append(trunc)
            if term or trunc:
                final[i] = o
                o, _ = env.reset()
                ended = True
            obs[i] = o
        self.rewards[:] = rewards
        self.terminated[:] = terminated
        self.truncated[:] = truncated
        infos = {"final_obs": self.final} if ended else {}
        return self.bufs[self.k], self.rewards, self.terminated, self.truncated, infos

    def close(self):
        for env in self.envs:
            env.close()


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
        limit = spec["time_limit"]
        envs = Envs(np, lambda: make_env(gym, args.env, args.gym_kwargs, limit), actor.envs, spec)
        obs = envs.reset(actor.seed)
        while not stop:
            try:
                actions = actor.act(obs)
            except zcdqn.LearnerReplaced:
                # A resumed learner: this process goes on with fresh episodes.
                obs = envs.reset(actor.seed)
                continue
            if actions is None:
                break
            next_obs, rewards, terminated, truncated, infos = envs.step(actions)
            actor.observe(obs, actions, rewards, terminated, truncated, next_obs, infos)
            obs = next_obs
        report = actor.finish()
    envs.close()
    print(json.dumps(report))


def run_evaluator(gym, zcdqn, args, spec):
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: None)
    env = make_env(gym, args.env, args.gym_kwargs, spec["time_limit"])
    report = zcdqn.serve_evaluations(args.run_id, json.dumps(spec), env, connect_timeout=args.connect_timeout)
    env.close()
    print(json.dumps(report))


def seconds(text):
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r} seconds, expected a positive number")
    return value


def kwargs_of(text):
    try:
        value = json.loads(text)
    except json.JSONDecodeError as e:
        raise argparse.ArgumentTypeError(f"{text!r} is not JSON ({e})") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"{text!r} is not a JSON object of keyword arguments")
    return value


def main():
    p = argparse.ArgumentParser(
        prog="gym_actor.py",
        description=__doc__.split("\n\n")[0],
        usage=__doc__.split("\n\n")[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--env", required=True, help="Gymnasium env id (e.g. CartPole-v1, MinAtar/Breakout-v1, ALE/Pong-v5)")
    p.add_argument("--gym-kwargs", type=kwargs_of, default={}, help="keyword arguments for gymnasium.make (JSON object)")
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
        spec = env_spec(gym, np, zcdqn, args.env, args.time_limit, args.gym_kwargs)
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
