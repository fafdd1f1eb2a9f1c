"""A real learner for the package's tests: `learner train --collect-only` of the
built binaries (ZCDQN_BIN, default target/release of this checkout), on a run id of
its own, stopped and cleaned up after each test."""

import json
import os
import pathlib
import subprocess
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
BIN = pathlib.Path(os.environ.get("ZCDQN_BIN", ROOT / "target" / "release"))


def cartpole_spec(time_limit=500):
    return {
        "name": "CartPole-v1",
        "obs_dim": 4,
        "num_actions": 2,
        "time_limit": time_limit,
        "solved_return": 475.0,
        "return_range": [0.0, 500.0],
    }


class Learner:
    """A collect-only learner of `spec` for one actor of `envs` envs."""

    def __init__(self, tmp, spec, envs=1, env_steps=100_000):
        learner = BIN / "learner"
        if not learner.is_file():
            pytest.fail(f"{learner} not built: run cargo build --release -p learner (or set ZCDQN_BIN)")
        self.run_id = f"pytest-{os.getpid()}-{time.time_ns()}"
        self.out = tmp / "run"
        spec_path = tmp / "spec.json"
        spec_path.write_text(json.dumps(spec))
        self.spec = json.dumps(spec)
        args = [str(learner), "train", "--run-id", self.run_id, "--out", str(self.out), "--quiet"]
        args += ["--env-spec", str(spec_path), "--actors", "1", "--envs-per-actor", str(envs)]
        args += ["--collect-only", "--env-steps", str(env_steps)]
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def summary(self, timeout=30, stop=False):
        """Waits for the learner to end (stopping it with SIGTERM first if `stop`);
        its summary.json."""
        if stop:
            self.proc.terminate()
        out, err = self.proc.communicate(timeout=timeout)
        assert self.proc.returncode == 0, f"learner failed: {err}"
        return json.loads((self.out / "summary.json").read_text())

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture
def learner(tmp_path):
    made = []

    def start(spec=None, envs=1, env_steps=100_000):
        made.append(Learner(tmp_path, spec or cartpole_spec(), envs, env_steps))
        return made[-1]

    yield start
    for l in made:
        l.stop()
