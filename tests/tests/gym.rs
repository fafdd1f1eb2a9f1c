//! Python actors of real Gymnasium envs on the Rust learner (`launch train --gym`,
//! `scripts/gym_actor.py`, the `zcdqn` package): Gymnasium's own CartPole-v1 solved
//! with exact books, a SIGKILLed Python actor restarted, LunarLander-v3 for a fixed
//! budget, every refusal before anything starts, and the package's own pytest suite.
//!
//! They need the Python environment of `scripts/python_env.sh` (Gymnasium with Box2D
//! and the zcdqn package built from this checkout): `ZCDQN_PYTHON` names its python.
//! Without it they say so and pass, unless `ZCDQN_REQUIRE_PYTHON=1` (`.ci/run`).

use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use integration_tests::{bin, python, read_json, repo, unique_run_id, TempDir};

/// `launch train` from the checkout (where it finds scripts/gym_actor.py), with
/// `python` as the venv's; the caller adds the flags.
fn launch_train(python: &Path) -> Command {
    let mut c = Command::new(bin("launch"));
    c.current_dir(repo()).env("ZCDQN_PYTHON", python).arg("train");
    c
}

/// `launch train ARGS` run to its end.
fn launch(python: &Path, args: &[&str]) -> Output {
    launch_train(python).args(args).output().expect("spawn launch")
}

fn assert_books_exact(s: &serde_json::Value) {
    let n = |k: &str| s[k].as_u64().unwrap_or_else(|| panic!("{k} in {s}"));
    assert_eq!(n("transitions_sent"), n("transitions_received") + n("transitions_dropped"), "{s}");
    assert_eq!((n("malformed_batches"), n("malformed_transitions")), (0, 0), "{s}");
}

/// Gymnasium's own CartPole-v1, two Python actors and the Python evaluator: solved
/// (an evaluation's greedy mean >= 475 over the evaluator's episodes), then a final
/// evaluation of the policy the run ended with, with exact books.
#[test]
fn gymnasium_cartpole_is_solved_by_python_actors_with_exact_books() {
    let Some(py) = python() else { return };
    let dir = TempDir::new("gym-cartpole");
    let out = dir.join("run");
    let o = launch(
        &py,
        &["--gym", "CartPole-v1", "--actors", "2", "--until-solved", "--env-steps", "100000", "--quiet", "--out", &out],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = read_json(&Path::new(&out).join("summary.json"));
    assert_eq!((s["env"].as_str(), s["stop_reason"].as_str()), (Some("CartPole-v1"), Some("solved")), "{s}");
    // The evaluation that solved it; the final one (of the policy trained on until
    // the stop, on other episodes) may fall short of 475, as learning.rs allows too.
    assert!(s["best_eval_mean_return"].as_f64().is_some_and(|m| m >= 475.0), "{s}");
    assert!(s["solved_at_env_steps"].as_u64().is_some_and(|n| n <= s["env_steps"].as_u64().unwrap()), "{s}");
    assert!(s["eval_mean_return"].as_f64().is_some_and(|m| (0.0..=500.0).contains(&m)), "{s}");
    assert_books_exact(&s);
    let spec = read_json(&Path::new(&out).join("env-spec.json"));
    assert_eq!((spec["obs_dim"].as_u64(), spec["time_limit"].as_u64()), (Some(4), Some(500)), "{spec}");
    let report = std::fs::read_to_string(Path::new(&out).join("evaluator.json")).unwrap();
    let report: serde_json::Value = serde_json::from_str(report.lines().last().unwrap()).unwrap();
    assert!(report["evaluations"].as_u64().is_some_and(|n| n >= 1), "{report}");
    for i in 0..2 {
        let a = read_json(&Path::new(&out).join(format!("actor-{i}.json")));
        assert!(a["env_steps"].as_u64().is_some_and(|n| n > 0) && a["transitions_sent"] == a["env_steps"], "{a}");
    }
}

/// The pids of run `run_id`'s Python actor `index` (not the evaluator).
fn python_actor(run_id: &str, index: u32) -> Vec<u32> {
    let mut pids = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().filter_map(Result::ok) {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else { continue };
        let cmd = std::fs::read(entry.path().join("cmdline")).unwrap_or_default();
        let args: Vec<String> = cmd.split(|&b| b == 0).map(|a| String::from_utf8_lossy(a).into_owned()).collect();
        let has = |w: &[&str]| args.windows(w.len()).any(|x| x == w);
        if args.iter().any(|a| a.ends_with("gym_actor.py"))
            && has(&["--run-id", run_id])
            && has(&["--index", &index.to_string()])
        {
            pids.push(pid);
        }
    }
    pids
}

/// `learner top --once` of run `run_id`: its text, empty while none answers.
fn top_once(run_id: &str) -> String {
    let top = Command::new(bin("learner")).args(["top", "--once", "--run-id", run_id, "--wait", "1"]).output();
    top.map(|o| String::from_utf8_lossy(&o.stdout).into_owned()).unwrap_or_default()
}

/// The cells of actor `index`'s row in a `learner top --once` frame.
fn actor_cells(top: &str, index: &str) -> Option<Vec<String>> {
    integration_tests::top_actor_rows(top).into_iter().find(|c| c[0] == index)
}

/// Sends `signal` to `pid` (ignoring a process already gone).
fn signal(name: &str, pid: u32) {
    let _ = Command::new("kill").args([&format!("-{name}"), &pid.to_string()]).status();
}

/// A process held with SIGSTOP, let go with SIGCONT when dropped (a failing
/// assertion cannot leave it stopped).
struct Held(u32);

impl Drop for Held {
    fn drop(&mut self) {
        signal("CONT", self.0);
    }
}

/// A Python actor killed with SIGKILL mid-run is started again with its index and
/// rejoins (its restart shown by `learner top`); the run still solves. The other
/// actor is held with SIGSTOP from before the kill until the restart is counted, so
/// no transition reaches the learner meanwhile and the run cannot solve first.
#[test]
fn a_killed_python_actor_is_restarted_and_the_run_still_solves() {
    let Some(py) = python() else { return };
    let dir = TempDir::new("gym-kill");
    let (out, run_id) = (dir.join("run"), unique_run_id("gym-kill"));
    let child = launch_train(&py)
        .args(["--gym", "CartPole-v1", "--actors", "2", "--run-id", &run_id, "--out", &out, "--quiet"])
        .args(["--until-solved", "--env-steps", "100000", "--learning-starts", "6000"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn launch");
    let child = integration_tests::Proc { child };
    let start = Instant::now();
    let (first, other) = loop {
        let top = top_once(&run_id);
        let (p0, p1) = (python_actor(&run_id, 0), python_actor(&run_id, 1));
        let alive = |i: &str| actor_cells(&top, i).is_some_and(|c| c[1] == "alive");
        if p0.len() == 1 && p1.len() == 1 && alive("0") && alive("1") {
            break (p0[0], p1[0]);
        }
        assert!(start.elapsed() < Duration::from_secs(30), "the Python actors did not join: {top}");
        std::thread::sleep(Duration::from_millis(100));
    };
    signal("STOP", other);
    let held = Held(other);
    signal("KILL", first);
    let restarts = |top: &str| actor_cells(top, "0").and_then(|c| c[6].parse::<u64>().ok()).unwrap_or(0);
    loop {
        let top = top_once(&run_id);
        if restarts(&top) >= 1 {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(60), "actor 0 was not restarted: {top}");
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(python_actor(&run_id, 0).iter().all(|&p| p != first), "actor 0's killed process is still there");
    drop(held);
    let (status, _) = child.wait(Duration::from_secs(120));
    assert!(status.success(), "launch failed");
    let s = read_json(&Path::new(&out).join("summary.json"));
    assert_eq!(s["stop_reason"], "solved", "{s}");
    assert!(s["actor_restarts"].as_u64().is_some_and(|n| n >= 1), "{s}");
    assert_books_exact(&s);
}

/// The learner of a `--gym` run killed with SIGKILL after a checkpoint: the launcher
/// resumes it (its env known only by the spec in the checkpoint's config), both
/// Python actors wait for it and rejoin as the same processes, and the books stay
/// exact across the two learners.
#[test]
fn a_killed_learner_is_resumed_and_the_python_actors_rejoin_it() {
    let Some(py) = python() else { return };
    let dir = TempDir::new("gym-learner-kill");
    let (out, run_id) = (dir.join("run"), unique_run_id("gym-learner-kill"));
    let mut child = launch_train(&py)
        .args(["--gym", "CartPole-v1", "--actors", "2", "--run-id", &run_id, "--out", &out, "--quiet"])
        .args(["--wait-for-learner", "30", "--checkpoint-every", "1", "--max-seconds", "6"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn launch");
    let err = integration_tests::stderr_of(&mut child);
    let (ck, start) = (Path::new(&out).join("checkpoint.bin"), Instant::now());
    while !(ck.exists() && python_actor(&run_id, 0).len() == 1 && python_actor(&run_id, 1).len() == 1) {
        assert!(start.elapsed() < Duration::from_secs(60), "no checkpoint or no actors");
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(500));
    let learner = learner_of(child.id());
    let _ = Command::new("kill").args(["-KILL", &learner.to_string()]).status();
    let status = integration_tests::wait_exit(&mut child, Duration::from_secs(150));
    let err = err.join().unwrap();
    assert!(status.success(), "launch failed: {err}");
    assert!(err.contains("resuming it"), "{err}");
    assert_eq!(err.matches("joining the learner of run").count(), 2, "{err}");
    for i in 0..2 {
        let text = std::fs::read_to_string(Path::new(&out).join(format!("actor-{i}.json"))).unwrap();
        let reports: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert_eq!(reports.len(), 1, "actor {i}: {reports:?}");
        assert_eq!(reports[0]["learner_reconnects"], 1, "{}", reports[0]);
    }
    let s = read_json(&Path::new(&out).join("summary.json"));
    assert_eq!((s["learner_resumes"].as_u64(), s["env"].as_str()), (Some(1), Some("CartPole-v1")), "{s}");
    assert_books_exact(&s);
}

/// Ctrl-C of a `--gym` run: the launcher stops the learner, both Python actors and
/// the Python evaluator (none left running), exits 130, and the run's books are exact
/// (each actor sent its final batch).
#[test]
fn ctrl_c_stops_every_python_process_with_exact_books() {
    use std::os::unix::process::CommandExt;
    let Some(py) = python() else { return };
    let dir = TempDir::new("gym-ctrl-c");
    let (out, run_id) = (dir.join("run"), unique_run_id("gym-ctrl-c"));
    let mut child = launch_train(&py)
        .args(["--gym", "CartPole-v1", "--actors", "2", "--run-id", &run_id, "--out", &out, "--quiet"])
        .args(["--max-seconds", "120"])
        .stderr(std::process::Stdio::piped())
        // Its own process group, signalled as a whole: what Ctrl-C in a terminal does.
        .process_group(0)
        .spawn()
        .expect("spawn launch");
    let err = integration_tests::stderr_of(&mut child);
    let start = Instant::now();
    while !(python_actor(&run_id, 0).len() == 1 && python_actor(&run_id, 1).len() == 1) {
        assert!(start.elapsed() < Duration::from_secs(60), "the Python actors did not start");
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs(2));
    let _ = Command::new("kill").args(["-s", "INT", "--", &format!("-{}", child.id())]).status();
    let status = integration_tests::wait_exit(&mut child, Duration::from_secs(60));
    let err = err.join().unwrap();
    assert_eq!(status.code(), Some(130), "{err}");
    std::thread::sleep(Duration::from_millis(300));
    let left: Vec<u32> = std::fs::read_dir("/proc")
        .unwrap()
        .filter_map(Result::ok)
        .filter(|e| {
            String::from_utf8_lossy(&std::fs::read(e.path().join("cmdline")).unwrap_or_default()).contains(&run_id)
        })
        .filter_map(|e| e.file_name().to_string_lossy().parse().ok())
        .collect();
    assert!(left.is_empty(), "processes of the run left running: {left:?}");
    let s = read_json(&Path::new(&out).join("summary.json"));
    assert_eq!(s["stop_reason"], "signal", "{s}");
    assert_books_exact(&s);
    assert_eq!(s["transitions_dropped"], 0, "{s}");
}

/// The `learner train` child of the launcher `parent`.
fn learner_of(parent: u32) -> u32 {
    let out = Command::new("pgrep").args(["-P", &parent.to_string(), "-x", "learner"]).output().unwrap();
    let pids: Vec<u32> =
        String::from_utf8_lossy(&out.stdout).split_whitespace().filter_map(|p| p.parse().ok()).collect();
    assert_eq!(pids.len(), 1, "learner children of {parent}: {pids:?}");
    pids[0]
}

/// LunarLander-v3 (Box2D) with two Python actors for a fixed budget: no malformed
/// transition, every episode's return inside the env's range, evaluations written.
#[test]
fn lunar_lander_runs_a_fixed_budget_with_evaluations() {
    let Some(py) = python() else { return };
    let dir = TempDir::new("gym-lunar");
    let out = dir.join("run");
    let o = launch(
        &py,
        &[
            "--gym",
            "LunarLander-v3",
            "--actors",
            "2",
            "--env-steps",
            "12000",
            "--eval-every",
            "4000",
            "--eval-episodes",
            "5",
            "--quiet",
            "--out",
            &out,
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = read_json(&Path::new(&out).join("summary.json"));
    assert_eq!((s["env"].as_str(), s["stop_reason"].as_str()), (Some("LunarLander-v3"), Some("limit")), "{s}");
    assert!(s["env_steps"].as_u64().is_some_and(|n| n >= 12000), "{s}");
    assert_books_exact(&s);
    let spec = read_json(&Path::new(&out).join("env-spec.json"));
    let (lo, hi) = (spec["return_range"][0].as_f64().unwrap(), spec["return_range"][1].as_f64().unwrap());
    let metrics = std::fs::read_to_string(Path::new(&out).join("metrics.csv")).unwrap();
    let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|&h| h == "return").expect("a return column");
    let returns: Vec<f64> = metrics.lines().skip(1).map(|l| l.split(',').nth(col).unwrap().parse().unwrap()).collect();
    assert!(returns.len() >= 10, "{} episodes", returns.len());
    assert!(returns.iter().all(|r| (lo..=hi).contains(r)), "returns outside [{lo}, {hi}]: {returns:?}");
    // The evaluations every 4 000 steps that finished before the run's end (the one
    // asked at 8 000 may still be playing when a fast run reaches 12 000: an
    // evaluation unanswered at the end is not written), and the final one.
    let evals = std::fs::read_to_string(Path::new(&out).join("evals.csv")).unwrap();
    assert!(evals.lines().count() >= 2, "{evals}");
    assert!(s["eval_mean_return"].as_f64().is_some_and(|r| (lo..=hi).contains(&r)), "final evaluation: {s}");
}

/// The returns of `out`'s metrics.csv, and its spec's return range.
fn returns_and_range(out: &str) -> (Vec<f64>, (f64, f64)) {
    let spec = read_json(&Path::new(out).join("env-spec.json"));
    let (lo, hi) = (spec["return_range"][0].as_f64().unwrap(), spec["return_range"][1].as_f64().unwrap());
    let metrics = std::fs::read_to_string(Path::new(out).join("metrics.csv")).unwrap();
    let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|&h| h == "return").expect("a return column");
    let returns = metrics.lines().skip(1).map(|l| l.split(',').nth(col).unwrap().parse().unwrap()).collect();
    (returns, (lo, hi))
}

/// MinAtar Breakout by name (the actor registers MinAtar's envs, whose bool planes
/// travel as 10 x 10 x 4 bytes; no time limit registered: the default applies),
/// trained for 20 000 env steps by two Python actors: exact books, nothing malformed
/// or skipped, every return inside the spec's range, and each transition at most
/// 448 bytes in shared memory (its record, the batch header's share and the starts).
/// Episodes cut every 3 steps (`--time-limit 3`) in 4 lockstep envs per actor: the
/// next episode's first observation then travels in a start record before its step
/// 0, a third of the transitions, more than a batch's one spare record holds, so the
/// actors send batches early when a transition and its start do not fit. Nothing is
/// lost, refused or skipped, every stream's episodes chain, and each transition costs
/// its record plus a third of a start's.
#[test]
fn truncations_every_few_steps_send_their_starts_with_exact_books() {
    let Some(py) = python() else { return };
    let dir = TempDir::new("gym-starts");
    let out = dir.join("run");
    let args = ["--gym", "CartPole-v1", "--time-limit", "3", "--actors", "2", "--envs-per-actor", "4"];
    let run = ["--send-batch", "8", "--frames", "2", "--collect-only", "--env-steps", "6000", "--quiet", "--out", &out];
    let o = launch(&py, &[&args[..], &run].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = read_json(&Path::new(&out).join("summary.json"));
    assert_books_exact(&s);
    assert_eq!((s["transitions_dropped"].as_u64(), s["skipped_transitions"].as_u64()), (Some(0), Some(0)), "{s}");
    assert_eq!(s["nstep_dropped"].as_u64(), Some(0), "{s}");
    let (steps, episodes) = (s["env_steps"].as_u64().unwrap(), s["episodes"].as_u64().unwrap());
    assert!(steps >= 6000 && episodes * 3 >= steps - 8 * 3, "{steps} env steps in {episodes} episodes: {s}");
    for i in 0..2 {
        let a = read_json(&Path::new(&out).join(format!("actor-{i}.json")));
        let (bytes, sent) = (a["shm_bytes"].as_f64().unwrap(), a["transitions_sent"].as_f64().unwrap());
        // A 56-byte record each, a start every third, and a 64-byte header every 8 or fewer.
        let per = bytes / sent;
        assert!(
            per > 56.0 * 4.0 / 3.0 + 64.0 / 8.0 && per < 56.0 * 4.0 / 3.0 + 64.0 / 2.0,
            "actor {i}: {per} bytes a transition"
        );
    }
}

#[test]
fn minatar_breakout_trains_by_name_with_exact_books() {
    let Some(py) = python() else { return };
    let dir = TempDir::new("gym-minatar");
    let out = dir.join("run");
    let args = ["--gym", "MinAtar/Breakout-v1", "--actors", "2", "--env-steps", "20000", "--eval-every", "10000"];
    let o = launch(&py, &[&args[..], &["--eval-episodes", "5", "--quiet", "--out", &out]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let spec = read_json(&Path::new(&out).join("env-spec.json"));
    assert_eq!(spec["obs_shape"], serde_json::json!([10, 10, 4]), "{spec}");
    assert_eq!((spec["obs_dtype"].as_str(), spec["obs_high"].as_f64()), (Some("u8"), Some(1.0)), "{spec}");
    assert_eq!(spec["time_limit"].as_u64(), Some(10_000), "MinAtar's documented default: {spec}");
    let s = read_json(&Path::new(&out).join("summary.json"));
    assert_eq!(s["stop_reason"].as_str(), Some("limit"), "{s}");
    assert!(s["env_steps"].as_u64().is_some_and(|n| n >= 20_000) && s["updates"].as_u64() > Some(10_000), "{s}");
    assert_books_exact(&s);
    assert_eq!((s["transitions_dropped"].as_u64(), s["skipped_transitions"].as_u64()), (Some(0), Some(0)), "{s}");
    let (returns, (lo, hi)) = returns_and_range(&out);
    assert!(returns.len() > 100, "{} episodes", returns.len());
    assert!(returns.iter().all(|r| (lo..=hi).contains(r)), "returns outside [{lo}, {hi}]: {returns:?}");
    for i in 0..2 {
        let a = read_json(&Path::new(&out).join(format!("actor-{i}.json")));
        let per = a["shm_bytes"].as_f64().unwrap() / a["transitions_sent"].as_f64().unwrap();
        assert!(per <= 448.0, "actor {i}: {per} bytes a transition: {a}");
    }
}

/// An Atari game by name: ALE Pong with the DQN preprocessing (84 x 84 grayscale
/// bytes, 4 frames stacked by default) through two Python actors for 5 000 env steps
/// (collection only: the learner takes every transition in): exact books, nothing
/// malformed, returns inside Pong's [-21, 21], each transition at most 7 120 bytes.
#[test]
fn ale_pong_runs_by_name_with_the_dqn_preprocessing_and_exact_books() {
    let Some(py) = python() else { return };
    let dir = TempDir::new("gym-pong");
    let out = dir.join("run");
    let o = launch(
        &py,
        &["--gym", "ALE/Pong-v5", "--actors", "2", "--collect-only", "--env-steps", "5000", "--quiet", "--out", &out],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let spec = read_json(&Path::new(&out).join("env-spec.json"));
    assert_eq!(spec["obs_shape"], serde_json::json!([84, 84, 1]), "{spec}");
    assert_eq!((spec["obs_dtype"].as_str(), spec["num_actions"].as_u64()), (Some("u8"), Some(6)), "{spec}");
    assert_eq!(spec["time_limit"].as_u64(), Some(27_000), "{spec}");
    let config = read_json(&Path::new(&out).join("config.json"));
    assert_eq!(config["train"]["network"]["frames"].as_u64(), Some(4), "{config}");
    let s = read_json(&Path::new(&out).join("summary.json"));
    assert!(s["env_steps"].as_u64().is_some_and(|n| n >= 5000), "{s}");
    assert_books_exact(&s);
    // Collect-only: nothing trained, nothing evaluated, no evaluator process started.
    assert!(s["eval_mean_return"].is_null(), "{s}");
    assert!(!Path::new(&out).join("evaluator.json").exists(), "an evaluator process ran");
    assert_eq!(s["transitions_dropped"].as_u64(), Some(0), "{s}");
    let (returns, _) = returns_and_range(&out);
    assert!(!returns.is_empty() && returns.iter().all(|r| (-21.0..=21.0).contains(r)), "{returns:?}");
    for i in 0..2 {
        let a = read_json(&Path::new(&out).join(format!("actor-{i}.json")));
        let per = a["shm_bytes"].as_f64().unwrap() / a["transitions_sent"].as_f64().unwrap();
        assert!(per <= 7056.0 + 64.0, "actor {i}: {per} bytes a transition: {a}");
    }
}

/// A module registering an env that writes the keyword arguments it was made with.
const KWARGS_ENV: &str = r#"
import json
import gymnasium as gym
import numpy as np
from gymnasium import spaces

class Recorder(gym.Env):
    def __init__(self, record, **kwargs):
        with open(record, "a") as f:
            f.write(json.dumps(kwargs, sort_keys=True) + "\n")
        self.observation_space, self.action_space = spaces.Box(0, 1, (3,), np.float32), spaces.Discrete(2)
    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(3, np.float32), {}
    def step(self, a):
        return np.ones(3, np.float32) * a, 1.0, False, False, {}

gym.register("Recorder-v0", entry_point=Recorder, max_episode_steps=7)
"#;

/// `--gym-kwargs` reaches `gymnasium.make` in every process of the run (the spec's,
/// each actor's, the evaluator's), as given.
#[test]
fn gym_kwargs_reach_gymnasium_make() {
    let Some(py) = python() else { return };
    let dir = TempDir::new("gym-kwargs");
    std::fs::write(dir.path().join("zc_kwargs_env.py"), KWARGS_ENV).unwrap();
    let record = dir.join("made.jsonl");
    let kwargs = serde_json::json!({ "record": record, "colour": "red", "size": [2, 3] }).to_string();
    let out = dir.join("run");
    let o = launch_train(&py)
        .env("PYTHONPATH", dir.path())
        .args(["--gym", "zc_kwargs_env:Recorder-v0", "--gym-kwargs", &kwargs, "--actors", "1"])
        .args(["--collect-only", "--env-steps", "300", "--quiet", "--out", &out])
        .output()
        .expect("spawn launch");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let made = std::fs::read_to_string(&record).unwrap();
    let lines: Vec<&str> = made.lines().collect();
    // The spec's env, the actor's and the evaluator's (at least).
    assert!(lines.len() >= 3, "{made}");
    assert!(lines.iter().all(|l| *l == r#"{"colour": "red", "size": [2, 3]}"#), "{made}");
    assert_books_exact(&read_json(&Path::new(&out).join("summary.json")));
}

/// CarRacing-v3 made discrete (`{"continuous": false}`): a u8 96 x 96 x 3 image and
/// Discrete(5) actions, with exact books.
#[test]
fn car_racing_made_discrete_runs_with_exact_books() {
    let Some(py) = python() else { return };
    let dir = TempDir::new("gym-car");
    let out = dir.join("run");
    let o = launch(
        &py,
        &[
            "--gym",
            "CarRacing-v3",
            "--gym-kwargs",
            r#"{"continuous": false}"#,
            "--actors",
            "1",
            "--collect-only",
            "--env-steps",
            "600",
            "--quiet",
            "--out",
            &out,
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let spec = read_json(&Path::new(&out).join("env-spec.json"));
    assert_eq!((spec["obs_shape"].clone(), spec["num_actions"].as_u64()), (serde_json::json!([96, 96, 3]), Some(5)));
    let s = read_json(&Path::new(&out).join("summary.json"));
    assert!(s["env_steps"].as_u64().is_some_and(|n| n >= 600), "{s}");
    assert_books_exact(&s);
}

/// A Python module registering envs the launcher must refuse (Gymnasium's
/// `module:Env-v0` ids import it first).
const REFUSED_ENVS: &str = r#"
import gymnasium as gym
import numpy as np
from gymnasium import spaces

class Fixed(gym.Env):
    def __init__(self, obs):
        self.observation_space, self.action_space = obs, spaces.Discrete(2)
    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}
    def step(self, a):
        return self.observation_space.sample(), 1.0, False, False, {}

gym.register("Video-v0", entry_point=lambda: Fixed(spaces.Box(0, 1, (2, 4, 4, 3), np.uint8)), max_episode_steps=10)
gym.register("Big-v0", entry_point=lambda: Fixed(spaces.Box(0, 1, (70000,), np.float32)), max_episode_steps=10)
gym.register("Huge-v0", entry_point=lambda: Fixed(spaces.Box(0, 255, (600, 600, 1), np.uint8)), max_episode_steps=10)
gym.register("Endless-v0", entry_point=lambda: Fixed(spaces.Box(0, 1, (3,), np.float32)))
"#;

/// Every refusal of `--gym`: one line naming what is wrong and what was expected,
/// exit 2, and nothing started (no run directory).
#[test]
fn gym_envs_that_cannot_run_are_refused_before_anything_starts() {
    let Some(py) = python() else { return };
    let dir = TempDir::new("gym-refused");
    std::fs::write(dir.path().join("zc_refused_envs.py"), REFUSED_ENVS).unwrap();
    let cases: [(&[&str], &str, &Path); 10] = [
        (&["--gym", "NoSuchEnv-v9"], "unknown Gymnasium env id 'NoSuchEnv-v9'", &py),
        (&["--gym", "Pendulum-v1"], "expected Discrete(n)", &py),
        (&["--gym", "zc_refused_envs:Video-v0"], "expected a Box of shape (n,), (H, W) or (H, W, C)", &py),
        (&["--gym", "zc_refused_envs:Big-v0"], "observations of 70000 f32 values (280000 bytes)", &py),
        (&["--gym", "zc_refused_envs:Huge-v0"], "observations of 360000 u8 values (360000 bytes)", &py),
        (&["--gym", "CartPole-v1", "--gym-kwargs", "{\"colour\": 1}"], "CartPole-v1 does not take them", &py),
        (
            &["--gym", "CartPole-v1", "--gym-kwargs", "{colour"],
            "invalid value '{colour' for --gym-kwargs: not JSON",
            &py,
        ),
        (&["--gym", "zc_refused_envs:Endless-v0"], "no max_episode_steps: give --time-limit T", &py),
        (&["--gym", "CartPole-v1", "--python", "/nonexistent/python"], "scripts/python_env.sh", &py),
        (&["--gym", "CartPole-v1", "--actor-bin", "/bin/sh"], "--gym and --actor-bin", &py),
    ];
    for (args, expected, python) in cases {
        let out = dir.join("run");
        let o = launch_train(python)
            .env("PYTHONPATH", dir.path())
            .args(args)
            .args(["--out", &out])
            .output()
            .expect("spawn launch");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().filter(|l| !l.trim().is_empty()).count(), 1, "{args:?}: one line, got {err}");
        assert!(err.contains(expected), "{args:?}: expected {expected:?} in {err}");
        assert!(!err.contains("panicked") && !Path::new(&out).exists(), "{args:?}: {err}");
    }
    // A Python that has Gymnasium but not the package (a module of that name that
    // fails to import, ahead of the installed one): the script says which command builds it.
    let hidden = dir.path().join("hidden");
    std::fs::create_dir_all(&hidden).unwrap();
    std::fs::write(hidden.join("zcdqn.py"), "raise ImportError('not built')\n").unwrap();
    let o = launch_train(&py)
        .env("PYTHONPATH", &hidden)
        .args(["--gym", "CartPole-v1", "--out", &dir.join("run")])
        .output()
        .expect("spawn launch");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("zcdqn package is not installed") && err.contains("scripts/python_env.sh"), "{err}");
    assert!(!Path::new(&dir.join("run")).exists());
}

/// The package's own tests (python/tests, pytest) against the built learner.
#[test]
fn the_zcdqn_package_tests_pass() {
    let Some(py) = python() else { return };
    let o = Command::new(&py)
        .current_dir(repo().join("python"))
        .env("ZCDQN_BIN", bin("learner").parent().unwrap())
        .args(["-m", "pytest", "tests", "-q", "-p", "no:cacheprovider"])
        .output()
        .expect("run pytest");
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{text}");
    assert!(text.contains(" passed"), "{text}");
}
