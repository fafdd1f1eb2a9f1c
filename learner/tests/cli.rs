//! The `learner` binary: flag validation, inline run outputs, determinism, plotting.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn learner(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_learner")).args(args).output().expect("spawn learner")
}

struct Dir(PathBuf);
impl Dir {
    fn new(tag: &str) -> Self {
        let p = std::env::temp_dir().join(format!("zc-dqn-cli-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        Self(p)
    }
    fn s(&self) -> &str {
        self.0.to_str().unwrap()
    }
}
impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn short_run(out: &str, seed: &str) -> Output {
    learner(&[
        "train",
        "--inline",
        "--quiet",
        "--seed",
        seed,
        "--env-steps",
        "2500",
        "--learning-starts",
        "300",
        // One stored transition per step, so the update count is exact.
        "--n-step",
        "1",
        "--eval-every",
        "1000",
        "--eval-episodes",
        "3",
        "--out",
        out,
    ])
}

/// metrics.csv without the wall-clock column.
fn episodes(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("metrics.csv"))
        .unwrap()
        .lines()
        .map(|l| l.split_once(',').unwrap().1.to_string())
        .collect()
}

#[test]
fn bad_flags_exit_2_naming_the_flag() {
    for (args, needle) in [
        (&["--batch", "512", "--buffer", "300"][..], "--batch"),
        (&["--frames", "0"][..], "--frames"),
        (&["--epsilon", "1.5"][..], "--epsilon"),
        (&["--hidden", "64,0"][..], "--hidden"),
        (&["--hidden", "64,x"][..], "--hidden"),
        (&["--algo", "sarsa"][..], "--algo"),
        (&["--epsilon-decay", "0.9,0.05"][..], "--epsilon-decay"),
        (&["--updates-per-step", "0"][..], "--updates-per-step"),
        (&["--buffer", "0"][..], "--buffer"),
        (&["--batch", "0"][..], "--batch"),
        (&["--batch=-4"][..], "--batch"),
        (&["--lr=-0.1"][..], "--lr"),
        (&["--epsilon=-0.1"][..], "--epsilon"),
        (&["--env-steps", "0"][..], "--env-steps"),
        (&["--n-step", "0"][..], "--n-step"),
        (&["--n-step", "501"][..], "--n-step"),
        (&["--per", "--per-alpha", "1.5"][..], "--per-alpha"),
        (&["--per", "--per-beta", "0.4"][..], "--per-beta"),
        (&["--per", "--per-beta", "0.4,1.5"][..], "--per-beta"),
        (&["--per", "--per-eps", "0"][..], "--per-eps"),
        (&["--per-init", "actor"][..], "--per-init"),
        (&["--per", "--per-init", "oracle"][..], "--per-init"),
        (&["--per", "--no-replay"][..], "--per"),
    ] {
        let mut full = vec!["train", "--inline"];
        full.extend_from_slice(args);
        let out = learner(&full);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn inline_run_writes_its_run_directory() {
    let dir = Dir::new("outputs");
    let out = short_run(dir.s(), "3");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let metrics = std::fs::read_to_string(dir.0.join("metrics.csv")).unwrap();
    let mut lines = metrics.lines();
    assert_eq!(lines.next(), Some("wall_s,actor,episode,return,length,epsilon,policy_version,updates,env_steps"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(rows.len() > 20);
    // Episode numbers run 0, 1, 2, ..., lengths add up to the env steps of finished
    // episodes, and each episode's env_steps is that sum at its end (one actor).
    let mut ended = 0u64;
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r[2], i.to_string());
        assert_eq!(r[3].parse::<f64>().unwrap(), r[4].parse::<f64>().unwrap());
        ended += r[4].parse::<u64>().unwrap();
        assert_eq!(r[8].parse::<u64>().unwrap(), ended, "row {i}");
    }
    // And a TensorBoard event file beside it (its contents: tests/tests/interop.rs).
    let events = learner::tensorboard::event_files(&dir.0).unwrap();
    assert_eq!(events.len(), 1, "{events:?}");
    let steps_in_rows: u64 = rows.iter().map(|r| r[4].parse::<u64>().unwrap()).sum();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.0.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["env_steps"], 2500);
    assert!(steps_in_rows <= 2500 && steps_in_rows > 2000);
    // 2500 steps, training from the 300th: 2201 updates at one update per step.
    assert_eq!(summary["updates"], 2201);
    assert_eq!(summary["transitions_dropped"], 0);
    assert_eq!(summary["episodes"].as_u64().unwrap() as usize, rows.len());
    assert!(summary["eval_mean_return"].as_f64().unwrap() >= 1.0);
    let evals = std::fs::read_to_string(dir.0.join("evals.csv")).unwrap();
    assert_eq!(evals.lines().count(), 1 + 2);
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.0.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["train"]["run"]["seed"], 3);
    assert_eq!(config["layout"], serde_json::json!([4, 64, 64, 2]));
    assert!(std::fs::metadata(dir.0.join("learning_curve.png")).unwrap().len() > 1000);
}

/// Prioritized replay with actor priorities, 3-step returns and a dueling head in one
/// run: config.json records every new flag, summary.json says which ran, and the
/// final checkpoint (a dueling network) evaluates.
#[test]
fn apex_options_are_recorded_and_their_checkpoint_evaluates() {
    let dir = Dir::new("apex");
    let out = learner(&[
        "train",
        "--inline",
        "--quiet",
        "--env-steps",
        "2500",
        "--learning-starts",
        "300",
        "--eval-every",
        "0",
        "--eval-episodes",
        "3",
        "--per",
        "--per-init",
        "actor",
        "--per-beta",
        "0.5,0.9",
        "--n-step",
        "3",
        "--dueling",
        "--out",
        dir.s(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let read = |f: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.0.join(f)).unwrap()).unwrap()
    };
    let config = read("config.json");
    let dqn = &config["train"]["dqn"];
    assert_eq!(dqn["n_step"], 3);
    assert_eq!(
        dqn["priority"],
        serde_json::json!({"per": true, "per_alpha": 0.6, "per_beta": [0.5, 0.9], "per_eps": 1e-6, "per_init": "actor"})
    );
    assert_eq!(config["train"]["network"]["dueling"], true);
    let summary = read("summary.json");
    assert_eq!(
        (summary["per"].as_bool(), summary["n_step"].as_u64(), summary["dueling"].as_bool()),
        (Some(true), Some(3), Some(true))
    );
    assert_eq!(summary["nstep_dropped"], 0);
    // One update per stored transition from the 300th on: the n-step windows hold back
    // at most 2 steps at the end, so 2199 to 2201 updates.
    let updates = summary["updates"].as_u64().unwrap();
    assert!((2199..=2201).contains(&updates), "{updates}");
    let ck = dir.0.join("checkpoint.bin");
    let res = learner(&["eval", "--checkpoint", ck.to_str().unwrap(), "--episodes", "2"]);
    assert!(res.status.success(), "{}", String::from_utf8_lossy(&res.stderr));
    let v: serde_json::Value = serde_json::from_slice(&res.stdout).unwrap();
    assert_eq!(v["updates"].as_u64(), Some(updates));
}

#[test]
fn same_seed_same_episodes() {
    let (a, b, c) = (Dir::new("det-a"), Dir::new("det-b"), Dir::new("det-c"));
    for (d, seed) in [(&a, "11"), (&b, "11"), (&c, "12")] {
        let out = short_run(d.s(), seed);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    }
    assert_eq!(episodes(&a.0), episodes(&b.0));
    assert_ne!(episodes(&a.0), episodes(&c.0));
}

#[test]
fn original_preset_is_recorded() {
    let dir = Dir::new("preset");
    let out = learner(&["train", "--inline", "--quiet", "--preset", "original", "--episodes", "3", "--out", dir.s()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.0.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["layout"], serde_json::json!([16, 200, 200, 200, 200, 200, 2]));
    assert_eq!(config["epsilon"], serde_json::json!({"kind": "constant", "epsilon": 0.09}));
    assert_eq!(config["train"]["dqn"]["optimizer"], "rmsprop");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.0.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["episodes"], 3);
    assert_eq!(summary["algo"], "dqn");
}

#[test]
fn plot_reports_a_missing_run() {
    let out = learner(&["plot", "--run", "/nonexistent/zc-dqn"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("metrics.csv") && !err.contains("panicked"), "{err}");
}

#[test]
fn eval_reads_the_final_checkpoint_and_refuses_bad_files() {
    let dir = Dir::new("ckpt");
    let out = short_run(dir.s(), "5");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let ck = dir.0.join("checkpoint.bin");
    let res = learner(&["eval", "--checkpoint", ck.to_str().unwrap(), "--episodes", "3"]);
    assert!(res.status.success(), "{}", String::from_utf8_lossy(&res.stderr));
    let v: serde_json::Value = serde_json::from_slice(&res.stdout).unwrap();
    assert_eq!(v["episodes"], 3);
    assert_eq!(v["updates"], 2201);
    assert!(v["mean_return"].as_f64().unwrap() >= 1.0);
    // Truncated, garbage and missing files: non-zero exit, "checkpoint" in the message, no panic.
    let bytes = std::fs::read(&ck).unwrap();
    let bad = dir.0.join("bad.bin");
    for content in [&bytes[..bytes.len() / 2], &b"not a checkpoint"[..]] {
        std::fs::write(&bad, content).unwrap();
        let res = learner(&["eval", "--checkpoint", bad.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&res.stderr);
        assert!(!res.status.success() && err.contains("checkpoint") && !err.contains("panicked"), "{err}");
    }
    let res = learner(&["eval", "--checkpoint", "/nonexistent/checkpoint.bin"]);
    assert!(!res.status.success() && String::from_utf8_lossy(&res.stderr).contains("checkpoint"));
}

#[test]
fn checkpoints_are_written_during_training_and_load_while_it_runs() {
    let dir = Dir::new("periodic");
    let out = format!("{}/run", dir.s());
    let mut child = Command::new(env!("CARGO_BIN_EXE_learner"))
        .args(["train", "--inline", "--quiet", "--max-seconds", "4", "--eval-every", "0"])
        .args(["--checkpoint-every", "0.3", "--out", &out])
        .spawn()
        .expect("spawn learner");
    let ck = Path::new(&out).join("checkpoint.bin");
    let start = std::time::Instant::now();
    while !ck.exists() {
        assert!(child.try_wait().unwrap().is_none(), "training ended before a periodic checkpoint");
        assert!(start.elapsed() < std::time::Duration::from_secs(3), "no checkpoint after 3 s");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    // Written while training runs, atomically: it loads at once.
    assert!(child.try_wait().unwrap().is_none(), "the checkpoint should predate the end of training");
    let eval = learner(&["eval", "--checkpoint", ck.to_str().unwrap(), "--episodes", "2"]);
    assert!(eval.status.success(), "{}", String::from_utf8_lossy(&eval.stderr));
    assert!(child.wait().unwrap().success());
    let bad = learner(&["train", "--inline", "--checkpoint-every=-1", "--out", &out]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--checkpoint-every"));
}

#[test]
fn an_out_directory_that_cannot_be_written_is_refused_up_front() {
    let dir = Dir::new("unwritable");
    std::fs::create_dir_all(&dir.0).unwrap();
    let file = dir.0.join("a-file");
    std::fs::write(&file, b"x").unwrap();
    let out = file.join("run");
    let r = learner(&["train", "--inline", "--env-steps", "10", "--out", out.to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(stderr.contains("--out") && stderr.contains("a-file"), "{stderr}");
    assert_eq!(std::fs::read(&file).unwrap(), b"x", "nothing already there is touched");
}

#[test]
fn a_checkpoint_that_cannot_be_written_is_reported_not_fatal() {
    let dir = Dir::new("ckfail");
    let out = format!("{}/run", dir.s());
    // A directory where the checkpoint file should go: every write of it fails (like a full disk).
    std::fs::create_dir_all(format!("{out}/checkpoint.bin/keep")).unwrap();
    let r = learner(&[
        "train",
        "--inline",
        "--quiet",
        "--max-seconds",
        "1",
        "--eval-every",
        "0",
        "--checkpoint-every",
        "0.2",
        "--out",
        &out,
    ]);
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{stderr}");
    assert!(
        stderr.contains("periodic checkpoint failed") && stderr.contains("final checkpoint could not be written"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{out}/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["checkpoint_written"], false);
    assert!(summary["env_steps"].as_u64().unwrap() > 0);
    // What was there before is untouched.
    assert!(Path::new(&format!("{out}/checkpoint.bin/keep")).is_dir());
    // And a normal run says it wrote one.
    let ok = format!("{}/ok", dir.s());
    assert!(learner(&["train", "--inline", "--quiet", "--env-steps", "300", "--out", &ok]).status.success());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{ok}/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["checkpoint_written"], true);
}

#[test]
fn resume_refuses_what_it_cannot_continue_exit_2() {
    let dir = Dir::new("resume-refused");
    std::fs::create_dir_all(&dir.0).unwrap();
    let check = |args: &[&str], needles: &[&str]| {
        let mut full = vec!["train", "--quiet"];
        full.extend_from_slice(args);
        let out = learner(&full);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        for n in needles {
            assert!(err.contains(n), "{args:?}: expected {n:?} in {err}");
        }
        assert!(!err.contains("panicked"), "{err}");
    };
    // No checkpoint in the directory.
    check(&["--resume", dir.s()], &["--resume", "no checkpoint.bin"]);
    // An inline run has a checkpoint but no actors to go on with.
    let run = dir.0.join("inline");
    assert!(short_run(run.to_str().unwrap(), "3").status.success());
    check(&["--resume", run.to_str().unwrap()], &["--resume", "inline"]);
    // A flag the checkpoint fixes.
    check(&["--resume", run.to_str().unwrap(), "--algo", "dqn"], &["--algo", "--resume"]);
    // A damaged checkpoint.
    let ck = run.join("checkpoint.bin");
    let bytes = std::fs::read(&ck).unwrap();
    std::fs::write(&ck, &bytes[..bytes.len() - 9]).unwrap();
    check(&["--resume", run.to_str().unwrap()], &["checkpoint", "truncated"]);
}
