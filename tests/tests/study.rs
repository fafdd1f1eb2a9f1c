//! `scripts/experiments.sh` and `learner record`: the study runs through the real
//! actor–learner system, resumes, shares identical runs between experiments, and
//! reports; a trained policy's episode is recorded as a GIF.

use std::path::{Path, PathBuf};
use std::process::Command;

/// Scripts use the binaries `cargo test` built: their own `cargo build` selects
/// other features (no dev-dependencies) and would rebuild them under the test.
const NO_BUILD: &str = "ZCDQN_NO_BUILD";

use integration_tests::{run, TempDir};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

fn experiments(args: &[&str]) -> std::process::Output {
    Command::new(root().join("scripts/experiments.sh"))
        .env(NO_BUILD, "1")
        .args(args)
        .output()
        .expect("run experiments.sh")
}

#[test]
fn study_runs_resumes_shares_and_reports() {
    let dir = TempDir::new("study");
    let out = dir.join("study");
    let args = ["--out", &out, "--only", "replay,aa", "--seeds", "2", "--episodes", "6", "--env-steps", "1200"];
    let first = experiments(&args);
    let stderr = String::from_utf8_lossy(&first.stderr);
    assert!(first.status.success(), "{stderr}");
    // 10 runs asked for; replay/replay and aa/a are the same configuration.
    assert!(stderr.contains("10 runs (2 shared with another experiment), 8 to run"), "{stderr}");
    let out = Path::new(&out);
    for cond in ["replay/replay", "replay/no-replay", "replay/no-replay-matched", "aa/a", "aa/b"] {
        for s in 1..=2 {
            let run = out.join(format!("{cond}/seed-{s}"));
            for f in ["config.json", "metrics.csv", "summary.json"] {
                assert!(run.join(f).exists(), "{} missing", run.join(f).display());
            }
        }
    }
    assert!(std::fs::symlink_metadata(out.join("aa/a/seed-1")).unwrap().file_type().is_symlink());
    let config = |run: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(out.join(run).join("config.json")).unwrap()).unwrap()
    };
    let c = config("replay/no-replay/seed-2");
    assert_eq!(c["train"]["dqn"]["no_replay"], true);
    assert_eq!(c["train"]["dqn"]["no_replay_matched"], false);
    assert_eq!(c["train"]["run"]["seed"], 2);
    assert_eq!(c["mode"], "multiprocess", "runs go through the actor–learner system");
    let matched = config("replay/no-replay-matched/seed-1");
    assert_eq!(matched["train"]["dqn"]["no_replay"], true);
    assert_eq!(matched["train"]["dqn"]["no_replay_matched"], true);
    // The matched control updates about as often as replay; plain no-replay once per batch.
    let updates = |run: &str| {
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join(run).join("summary.json")).unwrap()).unwrap();
        (s["updates"].as_u64().unwrap(), s["env_steps"].as_u64().unwrap())
    };
    let (u_replay, steps_replay) = updates("replay/replay/seed-1");
    let (u_matched, steps_matched) = updates("replay/no-replay-matched/seed-1");
    let (u_once, steps_once) = updates("replay/no-replay/seed-1");
    // (A batch learning starts with, and at most one intake per actor left at the end.)
    let slack = 256 + 2 * 64;
    assert!(u_replay + slack >= steps_replay && u_matched + slack >= steps_matched, "{u_replay} {u_matched}");
    assert!(u_once <= steps_once / 256, "{u_once} updates of {steps_once} steps");
    // The A/A pair: the same setting, seeds 1001.. for b.
    assert_eq!(config("aa/b/seed-2")["train"]["run"]["seed"], 1002);
    assert_eq!(config("aa/b/seed-2")["train"]["dqn"], config("aa/a/seed-2")["train"]["dqn"]);
    // study.csv: one row per run, the interface's columns first.
    let csv = std::fs::read_to_string(out.join("study.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with(
        "experiment,condition,seed,episodes,env_steps,mean_return_last_20,eval_mean_return,solved_at_env_steps"
    ));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 10);
    for r in &rows {
        let episodes: u64 = r[3].parse().unwrap();
        let steps: u64 = r[4].parse().unwrap();
        let score: f64 = r[5].parse().unwrap();
        assert!(episodes >= 6 && steps >= 1200 && (8.0..=500.0).contains(&score), "{r:?}");
    }
    // The columns the write-up's facts come from: the seed a run used (aa/b's are
    // offset), its update count as its summary has it.
    let col = |name: &str| header.split(',').position(|h| h == name).unwrap_or_else(|| panic!("{name}: {header}"));
    let (seed_used, updates_col) = (col("seed_used"), col("updates"));
    for r in &rows {
        let seed: u64 = r[2].parse().unwrap();
        let offset = if (r[0], r[1]) == ("aa", "b") { 1000 } else { 0 };
        assert_eq!(r[seed_used].parse::<u64>().ok(), Some(seed + offset), "{r:?}");
        let (u, _) = updates(&format!("{}/{}/seed-{seed}", r[0], r[1]));
        assert_eq!(r[updates_col].parse::<u64>().ok(), Some(u), "{r:?}");
    }
    for png in ["replay.png", "aa.png"] {
        let bytes = std::fs::read(out.join(png)).unwrap();
        assert!(bytes.starts_with(b"\x89PNG") && bytes.len() > 5000, "{png}");
    }
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(md.contains("### replay") && md.contains("| no-replay | 2 |"), "{md}");
    assert!(
        md.contains("### Noise floor (A/A)") && md.contains("| aa | b | a | score, episode budget | 2 vs 2 |"),
        "{md}"
    );
    // The committed part of a report (study.csv, curves.csv) redraws it without the runs.
    let copy = TempDir::new("study-redraw");
    for f in ["study.csv", "curves.csv"] {
        std::fs::copy(out.join(f), copy.path().join(f)).unwrap();
    }
    let r = run("learner", &["study", "--dir", &copy.path().to_string_lossy()]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(std::fs::read_to_string(copy.path().join("study.md")).unwrap(), md);
    assert_eq!(std::fs::read_to_string(copy.path().join("study.csv")).unwrap(), csv);
    assert!(copy.path().join("replay.png").exists());
    // A second call finds everything done and runs nothing.
    let before = std::fs::metadata(out.join("replay/no-replay/seed-1/summary.json")).unwrap().modified().unwrap();
    let again = experiments(&args);
    assert!(again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains(", 0 to run"));
    let after = std::fs::metadata(out.join("replay/no-replay/seed-1/summary.json")).unwrap().modified().unwrap();
    assert_eq!(before, after);
}

/// `long`: its own episode count, no env-step budget, rows in long.csv (the columns of
/// study.csv), a figure beside the others; only when asked for.
#[test]
fn long_runs_have_their_own_budget_and_csv() {
    let dir = TempDir::new("study-long");
    let out = dir.join("study");
    let args = ["--out", &out, "--only", "long", "--seeds", "1", "--long-episodes", "4", "--episodes", "2"];
    let r = experiments(&args);
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{stderr}");
    assert!(stderr.contains("5 runs (0 shared with another experiment), 5 to run"), "{stderr}");
    let out = Path::new(&out);
    for cond in ["dqn", "ddqn", "ddqn-original", "no-target", "decay"] {
        let c: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join(format!("long/{cond}/seed-1/config.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(c["train"]["run"]["episodes"], 4, "{cond}");
        assert_eq!(c["train"]["run"]["min_env_steps"], 0, "{cond}");
    }
    let long = std::fs::read_to_string(out.join("long.csv")).unwrap();
    let study = std::fs::read_to_string(out.join("study.csv")).unwrap();
    assert_eq!(long.lines().next(), study.lines().next(), "the columns of study.csv");
    assert_eq!(study.lines().count(), 1, "no rows but long's, and those go to long.csv");
    let rows: Vec<&str> = long.lines().skip(1).collect();
    assert_eq!(rows.len(), 5);
    assert!(rows.iter().all(|r| r.starts_with("long,") && r.split(',').nth(10) == Some("4")), "{long}");
    assert!(std::fs::read(out.join("long.png")).unwrap().starts_with(b"\x89PNG"));
    // Not part of a plain study.
    let plain = experiments(&["--out", &dir.join("plain"), "--only", "bogus"]);
    assert!(String::from_utf8_lossy(&plain.stderr).contains(", long"));
}

#[test]
fn study_flags_are_checked_before_anything_runs() {
    let dir = TempDir::new("study-bad");
    let out = dir.join("never");
    for (args, needle) in [
        (vec!["--out", &out, "--only", "bogus"], "unknown experiment 'bogus'"),
        (vec!["--out", &out, "--seeds", "0"], "--seeds"),
        (vec!["--out", &out, "--jobs", "x"], "--jobs"),
        (vec!["--seeds", "2"], "--out DIR is required"),
    ] {
        let r = experiments(&args);
        let stderr = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
    assert!(!Path::new(&out).join("epsilon").exists());
}

#[test]
fn record_writes_a_gif_of_a_greedy_episode() {
    let dir = TempDir::new("record");
    let rund = dir.join("run");
    let r =
        run("learner", &["train", "--inline", "--quiet", "--env-steps", "1500", "--eval-every", "0", "--out", &rund]);
    assert!(r.status.success());
    let gif = dir.join("episode.gif");
    let ck = format!("{rund}/checkpoint.bin");
    let r = run("learner", &["record", "--checkpoint", &ck, "--out", &gif, "--seed", "4", "--every", "1"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let report: serde_json::Value = serde_json::from_str(String::from_utf8_lossy(&r.stdout).trim()).unwrap();
    let steps = report["steps"].as_u64().unwrap();
    assert!(steps >= 1 && report["return"].as_f64() == Some(steps as f64), "{report}");
    let bytes = std::fs::read(&gif).unwrap();
    assert!(bytes.starts_with(b"GIF89a"));
    // One frame per step plus the initial state.
    let mut decoder = gif::DecodeOptions::new().read_info(bytes.as_slice()).unwrap();
    let mut frames = 0u64;
    while let Some(f) = decoder.read_next_frame().unwrap() {
        assert_eq!((f.width, f.height), (480, 240));
        frames += 1;
    }
    assert_eq!(frames, steps + 1);
    // The same seed gives the same episode.
    let r2 = run("learner", &["record", "--checkpoint", &ck, "--out", &gif, "--seed", "4", "--every", "1"]);
    assert_eq!(r2.stdout, r.stdout);
    // A bad checkpoint is refused, naming it.
    let bad = dir.join("bad.bin");
    std::fs::write(&bad, b"not a checkpoint").unwrap();
    let r = run("learner", &["record", "--checkpoint", &bad, "--out", &gif]);
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("checkpoint"));
    let r = run("learner", &["record", "--checkpoint", &ck, "--out", &gif, "--every", "0"]);
    assert_eq!(r.status.code(), Some(2));
}
