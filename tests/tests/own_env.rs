//! An environment of the user's own (`examples/gridworld`, a grid world that is no
//! Gymnasium port) through the whole multi-process system: its own actor and learner
//! binaries (`actor::cli::main` and `learner::cli::main` with its maker), the
//! built-in learner serving it by its spec alone (`--env-spec`, at 128 observation
//! floats), and the refusals: bad specs, and actors of another env or observation
//! size.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use integration_tests::{bin, read_json, run, unique_run_id, Proc, TempDir};

const T: Duration = Duration::from_secs(120);

/// The grid world's actor `index` of run `run_id` on a `grid` (`WxH`) grid.
fn grid_actor(grid: &str, run_id: &str, index: u32) -> Proc {
    let child = Command::new(bin("gridworld-actor"))
        .args(["--run-id", run_id, "--index", &index.to_string()])
        .env("GRIDWORLD", grid)
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn gridworld-actor");
    Proc { child }
}

/// What every finished run's books must say: everything sent taken in, nothing malformed.
fn assert_books_exact(s: &serde_json::Value) {
    let n = |k: &str| s[k].as_u64().unwrap_or_else(|| panic!("{k} in {s}"));
    assert_eq!(n("transitions_sent"), n("transitions_received"), "{s}");
    assert_eq!((n("transitions_dropped"), n("malformed_batches"), n("malformed_transitions")), (0, 0, 0), "{s}");
}

/// The grid world's own learner and two of its actors, over iceoryx2: solved (mean
/// greedy return ≥ 0.9) with exact books; the run's config carries the env's spec;
/// its checkpoint evaluates and records with the env's learner, and the built-in
/// learner, which cannot step it, refuses it by name.
#[test]
fn the_example_env_is_solved_through_real_processes_with_exact_books() {
    let dir = TempDir::new("gridworld");
    let out = dir.join("run");
    let run_id = unique_run_id("gridworld");
    let learner = Proc::spawn(
        "gridworld-learner",
        &[
            "train",
            "--run-id",
            &run_id,
            "--actors",
            "2",
            "--until-solved",
            "--env-steps",
            "60000",
            "--quiet",
            "--out",
            &out,
        ],
    );
    let actors: Vec<Proc> = (0..2).map(|i| grid_actor("5x5", &run_id, i)).collect();
    let (status, stdout) = learner.wait(T);
    assert!(status.success(), "{stdout}");
    for a in actors {
        let (status, report) = a.wait(Duration::from_secs(20));
        assert!(status.success(), "{report}");
    }
    let run_dir = Path::new(&out);
    let s = read_json(&run_dir.join("summary.json"));
    assert_eq!((s["env"].as_str(), s["stop_reason"].as_str()), (Some("GridWorld-5x5-v0"), Some("solved")), "{s}");
    assert!(s["eval_mean_return"].as_f64().unwrap() >= 0.9, "{s}");
    assert_books_exact(&s);
    let config = read_json(&run_dir.join("config.json"));
    assert_eq!(config["train"]["env_spec"]["obs_dim"], 25, "{config}");
    assert_eq!(config["train"]["env_spec"]["name"], "GridWorld-5x5-v0");

    let ck = run_dir.join("checkpoint.bin");
    let ck = ck.to_str().unwrap();
    let e = run("gridworld-learner", &["eval", "--checkpoint", ck, "--episodes", "20"]);
    assert!(e.status.success(), "{}", String::from_utf8_lossy(&e.stderr));
    let ev: serde_json::Value = serde_json::from_slice(&e.stdout).unwrap();
    assert_eq!(ev["env"], "GridWorld-5x5-v0");
    assert!(ev["mean_return"].as_f64().unwrap() > 0.5, "{ev}");
    let gif = dir.join("episode.gif");
    let r = run("gridworld-learner", &["record", "--checkpoint", ck, "--out", &gif]);
    assert!(r.status.success() && std::fs::read(&gif).unwrap().starts_with(b"GIF89a"));
    let refused = run("learner", &["eval", "--checkpoint", ck]);
    let err = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{err}");
    assert!(err.contains("GridWorld-5x5-v0") && err.contains("cannot step it"), "{err}");
}

/// `learner train --env-spec FILE` runs a learner for an env in no registry, at 128
/// observation floats: actors that bring the env (the 8 × 16 grid) train through it
/// with exact books, and an evaluator process that brings it (`gridworld-actor
/// --evaluate`) plays the evaluations the learner cannot. An actor with no such env
/// (the built-in `actor`), or of the same name with another observation size, is
/// refused with exit 3.
#[test]
fn a_learner_serves_an_env_known_only_by_its_spec() {
    let dir = TempDir::new("envspec");
    let spec = dir.join("spec.json");
    let text = r#"{"name": "GridWorld-8x16-v0", "obs_dim": 128, "num_actions": 4, "time_limit": 96, "solved_return": 0.9, "return_range": [-0.96, 1.0]}"#;
    std::fs::write(&spec, text).unwrap();
    let out = dir.join("run");
    let run_id = unique_run_id("envspec");
    let learner = Proc::spawn(
        "learner",
        &[
            "train",
            "--env-spec",
            &spec,
            "--run-id",
            &run_id,
            "--actors",
            "2",
            "--env-steps",
            "4000",
            "--quiet",
            "--out",
            &out,
        ],
    );
    let actors: Vec<Proc> = (0..2).map(|i| grid_actor("8x16", &run_id, i)).collect();
    let evaluator = Command::new(bin("gridworld-actor"))
        .args(["--run-id", &run_id, "--evaluate"])
        .env("GRIDWORLD", "8x16")
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn the evaluator");
    let evaluator = Proc { child: evaluator };
    // Index 2 and 3 do not belong to the run's two actors, but the learner keeps spare
    // slots: an actor of another env is refused before it sends anything.
    let builtin = run("actor", &["--run-id", &run_id, "--index", "2"]);
    let err = String::from_utf8_lossy(&builtin.stderr);
    assert_eq!(builtin.status.code(), Some(3), "{err}");
    assert!(err.contains("GridWorld-8x16-v0, an env this actor does not have"), "{err}");
    let (status, stdout) = learner.wait(T);
    assert!(status.success(), "{stdout}");
    for a in actors {
        assert!(a.wait(Duration::from_secs(20)).0.success());
    }
    let (status, report) = evaluator.wait(Duration::from_secs(30));
    assert!(status.success(), "{report}");
    let report: serde_json::Value = serde_json::from_str(report.trim()).unwrap();
    let s = read_json(&Path::new(&out).join("summary.json"));
    assert_eq!(s["env"], "GridWorld-8x16-v0");
    assert!(s["env_steps"].as_u64().unwrap() >= 4000 && s["updates"].as_u64().unwrap() > 0, "{s}");
    let evals = std::fs::read_to_string(Path::new(&out).join("evals.csv")).unwrap();
    let rows = evals.lines().count() - 1;
    assert!(rows >= 1, "{evals}");
    // Each periodic evaluation and the final one, played by the evaluator process.
    // (one more if a periodic request was still in flight when the run stopped)
    let played = report["evaluations"].as_u64().unwrap();
    assert!((rows as u64 + 1..=rows as u64 + 2).contains(&played), "{report} {evals}");
    assert!(s["eval_mean_return"].as_f64().is_some_and(|m| (-0.96..=1.0).contains(&m)), "{s}");
    assert_books_exact(&s);

    // Same name, another observation size: the 5 × 5 actor (25 floats) under a spec of 30.
    let wrong = dir.join("wrong.json");
    std::fs::write(&wrong, text.replace("8x16", "5x5").replace("128", "30")).unwrap();
    let run_id = unique_run_id("envspec-size");
    let learner = Proc::spawn(
        "learner",
        &[
            "train",
            "--env-spec",
            &wrong,
            "--run-id",
            &run_id,
            "--actors",
            "1",
            "--env-steps",
            "500",
            "--quiet",
            "--out",
            &dir.join("wrong"),
        ],
    );
    let (status, _) = grid_actor("5x5", &run_id, 0).wait(T);
    assert_eq!(status.code(), Some(3));
    drop(learner);
}

/// Bad specs are refused before anything starts, exit 2, naming the field: no
/// actions, an observation of 0 floats or above the maximum (both sizes named), a
/// non-finite threshold, an unknown key; and `--env-spec` with `--inline` or
/// `--evaluator learner`, which need this process to step the env.
#[test]
fn bad_env_specs_are_refused_naming_the_field() {
    let dir = TempDir::new("badspec");
    let good = r#""name": "MyEnv-v0", "obs_dim": 6, "num_actions": 3, "time_limit": 500, "solved_return": 100.0, "return_range": [0.0, 500.0]"#;
    for (name, body, needle) in [
        ("actions", good.replace(r#""num_actions": 3"#, r#""num_actions": 0"#), "`num_actions` is 0"),
        ("zero", good.replace(r#""obs_dim": 6"#, r#""obs_dim": 0"#), "`obs_dim` is 0"),
        (
            "big",
            good.replace(r#""obs_dim": 6"#, r#""obs_dim": 300"#),
            "`obs_dim` is 300, expected an observation size of 1 to 256",
        ),
        ("inf", good.replace("100.0", "1e999"), "not an env spec"),
        ("key", format!("{good}, \"colour\": 1"), "unknown field `colour`"),
    ] {
        let path = dir.join(&format!("{name}.json"));
        std::fs::write(&path, format!("{{{body}}}")).unwrap();
        let o = run("learner", &["train", "--env-spec", &path, "--env-steps", "100", "--out", &dir.join(name)]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(needle) && err.contains(&path), "{name}: {err}");
        assert!(!err.contains("panicked") && !Path::new(&dir.join(name)).exists(), "{name}: {err}");
    }
    let path = dir.join("good.json");
    std::fs::write(&path, format!("{{{good}}}")).unwrap();
    for (flag, needle) in [("--inline", "cannot step MyEnv-v0"), ("--evaluator=learner", "for --evaluator")] {
        let o = run("learner", &["train", "--env-spec", &path, flag, "--env-steps", "100", "--out", &dir.join("x")]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{flag}: {err}");
        assert!(err.contains(needle), "{flag}: {err}");
    }
    let missing = run("learner", &["train", "--env-spec", &dir.join("none.json")]);
    assert_eq!(missing.status.code(), Some(2));
}

/// The launcher supervises a run of an env it has no code for: the stock learner with
/// the env's spec (`--env-spec`), and the env's own actor binary (`--actor-bin`) for
/// the two actors and the evaluator process it starts by default: solved, with exact
/// books and the evaluator's report.
#[test]
fn the_launcher_runs_an_env_of_its_own_actor_binary() {
    let dir = TempDir::new("launch-own");
    let spec = dir.join("spec.json");
    let text = r#"{"name": "GridWorld-5x5-v0", "obs_dim": 25, "num_actions": 4, "time_limit": 40, "solved_return": 0.9, "return_range": [-0.4, 1.0]}"#;
    std::fs::write(&spec, text).unwrap();
    let out = dir.join("run");
    let actor = bin("gridworld-actor");
    let o = Command::new(bin("launch"))
        .args(["train", "--actor-bin", actor.to_str().unwrap(), "--env-spec", &spec, "--actors", "2"])
        .args(["--until-solved", "--env-steps", "60000", "--quiet", "--out", &out])
        .output()
        .expect("spawn launch");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let s = read_json(&Path::new(&out).join("summary.json"));
    assert_eq!((s["env"].as_str(), s["stop_reason"].as_str()), (Some("GridWorld-5x5-v0"), Some("solved")), "{s}");
    assert!(s["eval_mean_return"].as_f64().is_some_and(|m| m >= 0.5), "{s}");
    assert_books_exact(&s);
    let report = std::fs::read_to_string(Path::new(&out).join("evaluator.json")).unwrap();
    let report: serde_json::Value = serde_json::from_str(report.lines().last().unwrap()).unwrap();
    assert!(report["evaluations"].as_u64().is_some_and(|n| n >= 2), "{report}");
}
