//! Other environments through the whole system: `--env acrobot` and `--env
//! mountaincar` on `learner train` (inline and with actor processes over iceoryx2),
//! their checkpoints with `learner eval`, `record` and `export`, and a checkpoint or
//! a peer of another env refused by name.

use std::path::Path;
use std::time::Duration;

use integration_tests::{read_json, run, unique_run_id, Proc, TempDir};

const T: Duration = Duration::from_secs(120);

fn csv_column(path: &Path, name: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no {name} in {header:?}"));
    lines.map(|l| l.split(',').nth(i).unwrap().parse().unwrap()).collect()
}

/// Acrobot inline with the defaults and `--until-solved`: the run stops at the first
/// evaluation at or above Gymnasium's threshold (−100, not CartPole's 475), every
/// earlier one below it; the episodes are Acrobot's (returns in [−500, 0], at most 500
/// steps). Its checkpoint evaluates, records and exports as Acrobot, and is refused
/// for CartPole with a message naming both.
#[test]
fn acrobot_solves_inline_and_its_checkpoint_is_acrobots() {
    let dir = TempDir::new("acrobot");
    let out = dir.join("run");
    let o = run("learner", &["train", "--inline", "--quiet", "--env", "acrobot", "--until-solved", "--out", &out]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let run_dir = Path::new(&out);
    let config = read_json(&run_dir.join("config.json"));
    assert_eq!(config["train"]["env"], "acrobot");
    let summary = read_json(&run_dir.join("summary.json"));
    assert_eq!(summary["stop_reason"], "solved", "{summary}");
    let evals = csv_column(&run_dir.join("evals.csv"), "mean_return");
    let (last, earlier) = evals.split_last().unwrap();
    assert!(*last >= -100.0 && earlier.iter().all(|&m| m < -100.0), "{evals:?}");
    let returns = csv_column(&run_dir.join("metrics.csv"), "return");
    let lengths = csv_column(&run_dir.join("metrics.csv"), "length");
    assert!(returns.iter().all(|&r| (-500.0..=0.0).contains(&r)), "{returns:?}");
    assert!(lengths.iter().all(|&l| l <= 500.0) && lengths.contains(&500.0), "no episode ran the 500 steps");
    assert!(run_dir.join("learning_curve.png").exists());

    let ck = run_dir.join("checkpoint.bin");
    let ck = ck.to_str().unwrap();
    let e = run("learner", &["eval", "--checkpoint", ck, "--episodes", "5"]);
    assert!(e.status.success(), "{}", String::from_utf8_lossy(&e.stderr));
    let ev: serde_json::Value = serde_json::from_slice(&e.stdout).unwrap();
    assert_eq!(ev["env"], "Acrobot-v1");
    assert!(ev["mean_return"].as_f64().unwrap() > -500.0, "{ev}");
    for cmd in [
        vec!["eval", "--checkpoint", ck, "--env", "cartpole"],
        vec!["record", "--checkpoint", ck, "--env", "mountaincar", "--out", "x.gif"],
        vec!["export", "--checkpoint", ck, "--env", "cartpole", "--out", "x.onnx"],
    ] {
        let r = run("learner", &cmd);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{cmd:?}: {err}");
        assert!(err.contains("--env") && err.contains("Acrobot-v1") && !err.contains("panicked"), "{err}");
    }
    let gif = dir.join("acrobot.gif");
    let r = run("learner", &["record", "--checkpoint", ck, "--env", "acrobot", "--out", &gif]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let bytes = std::fs::read(&gif).unwrap();
    // Acrobot's picture is square (GIF logical screen width and height, little-endian).
    let (w, h) = (u16::from_le_bytes([bytes[6], bytes[7]]), u16::from_le_bytes([bytes[8], bytes[9]]));
    assert_eq!(w, h, "Acrobot is drawn square");
    let st = dir.join("policy.safetensors");
    let r = run("learner", &["export", "--checkpoint", ck, "--out", &st]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let bytes = std::fs::read(&st).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    assert_eq!(header["__metadata__"]["env_id"], "Acrobot-v1");
    // 6 observations × 1 frame in, 3 actions out.
    let sizes = header["__metadata__"]["sizes"].as_str().unwrap().to_string();
    assert!(sizes.starts_with("6,") && sizes.ends_with(",3"), "{sizes}");
}

/// MountainCar through actor processes: 2 actors over iceoryx2 for 4 000 env steps;
/// every transition arrives and passes the learner's checks for MountainCar's
/// observation size and actions; the episodes are MountainCar's (−1 a step, 200 at most).
#[test]
fn mountaincar_runs_with_actor_processes() {
    let dir = TempDir::new("mcar");
    let out = dir.join("run");
    let run_id = unique_run_id("mcar");
    let args = [
        "train",
        "--run-id",
        &run_id,
        "--actors",
        "2",
        "--env",
        "mountaincar",
        "--env-steps",
        "4000",
        "--eval-every",
        "0",
        "--eval-episodes",
        "2",
        "--out",
        &out,
        "--quiet",
    ];
    let learner = Proc::spawn("learner", &args);
    let actors: Vec<Proc> =
        (0..2).map(|i| Proc::spawn("actor", &["--run-id", &run_id, "--index", &i.to_string()])).collect();
    let (status, _) = learner.wait(T);
    assert!(status.success(), "learner failed");
    for a in actors {
        assert!(a.wait(Duration::from_secs(10)).0.success(), "actor failed");
    }
    let summary = read_json(&Path::new(&out).join("summary.json"));
    assert!(summary["transitions_received"].as_u64().unwrap() >= 4000, "{summary}");
    assert_eq!(summary["malformed_transitions"], 0, "{summary}");
    assert_eq!(summary["malformed_batches"], 0, "{summary}");
    let metrics = Path::new(&out).join("metrics.csv");
    let (returns, lengths) = (csv_column(&metrics, "return"), csv_column(&metrics, "length"));
    assert!(!returns.is_empty());
    for (r, l) in returns.iter().zip(&lengths) {
        assert!(*l <= 200.0 && *r == -*l, "return {r}, length {l}");
    }
}

/// An actor told `--env acrobot` refuses a CartPole learner, naming both envs, with
/// the exit code of a mismatch (3: the launcher does not restart it).
#[test]
fn an_actor_of_another_env_is_refused() {
    let dir = TempDir::new("envmismatch");
    let out = dir.join("run");
    let run_id = unique_run_id("envmismatch");
    let learner = Proc::spawn(
        "learner",
        &[
            "train",
            "--run-id",
            &run_id,
            "--actors",
            "1",
            "--max-seconds",
            "20",
            "--eval-every",
            "0",
            "--out",
            &out,
            "--quiet",
        ],
    );
    let r = run("actor", &["--run-id", &run_id, "--index", "0", "--env", "acrobot"]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(3), "{err}");
    assert!(err.contains("env mismatch") && err.contains("Acrobot-v1") && err.contains("CartPole-v1"), "{err}");
    learner.interrupt();
    assert!(learner.wait(T).0.success(), "learner should stop cleanly on SIGINT");
}

/// `--solve-return` defaults to the env's threshold, and a given one wins; a
/// non-finite one is refused by name.
#[test]
fn the_solve_threshold_is_the_envs_unless_given() {
    let dir = TempDir::new("threshold");
    for (env, given, expect) in
        [("mountaincar", None, -110.0), ("acrobot", Some("-150"), -150.0), ("cartpole", None, 475.0)]
    {
        let out = dir.join(env);
        let mut args = vec!["train", "--inline", "--quiet", "--env", env, "--env-steps", "300", "--out", &out];
        if let Some(g) = given {
            args.extend(["--solve-return", g]);
        }
        let o = run("learner", &args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let summary = read_json(&Path::new(&out).join("summary.json"));
        assert_eq!(summary["solve_return"].as_f64(), Some(expect), "{env}: {summary}");
    }
    let o = run("learner", &["train", "--inline", "--solve-return", "inf", "--out", &dir.join("x")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--solve-return"));
}
