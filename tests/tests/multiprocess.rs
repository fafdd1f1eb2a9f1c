//! The real actor–learner system: a learner process and actor processes over
//! iceoryx2 shared memory, each test with its own run id.

use std::path::Path;
use std::time::{Duration, Instant};

/// Scripts use the binaries `cargo test` built: their own `cargo build` selects
/// other features (no dev-dependencies) and would rebuild them under the test.
const NO_BUILD: &str = "ZCDQN_NO_BUILD";

use integration_tests::{read_json, unique_run_id, Proc, TempDir};

const T: Duration = Duration::from_secs(90);

fn learner_args<'a>(run_id: &'a str, out: &'a str, actors: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec!["train", "--run-id", run_id, "--actors", actors, "--out", out, "--quiet"];
    v.extend_from_slice(extra);
    v
}

#[test]
fn transitions_from_every_actor_arrive_and_accounting_is_exact() {
    let dir = TempDir::new("mp");
    let run_id = unique_run_id("mp");
    let out = dir.join("run");
    let learner = Proc::spawn(
        "learner",
        &learner_args(&run_id, &out, "3", &["--env-steps", "6000", "--eval-every", "0", "--n-step", "1"]),
    );
    let actors: Vec<Proc> =
        (0..3).map(|i| Proc::spawn("actor", &["--run-id", &run_id, "--index", &i.to_string()])).collect();
    let (status, _) = learner.wait(T);
    assert!(status.success(), "learner failed");
    // Every actor stops by itself once the learner is done.
    let reports: Vec<serde_json::Value> = actors
        .into_iter()
        .map(|a| {
            let (status, stdout) = a.wait(Duration::from_secs(10));
            assert!(status.success(), "actor failed");
            serde_json::from_str(stdout.trim()).expect("actor report")
        })
        .collect();
    let summary = read_json(&Path::new(&out).join("summary.json"));
    let sent: u64 = reports.iter().map(|r| r["transitions_sent"].as_u64().unwrap()).sum();
    assert_eq!(summary["transitions_sent"].as_u64(), Some(sent));
    let (received, dropped) =
        (summary["transitions_received"].as_u64().unwrap(), summary["transitions_dropped"].as_u64().unwrap());
    assert_eq!(sent, received + dropped);
    assert_eq!(dropped, 0, "credit flow control should never drop");
    assert!(received >= 6000);
    assert_eq!(summary["actors"], 3);
    for r in &reports {
        // Each actor contributed and loaded newer weights than version 0.
        assert!(r["env_steps"].as_u64().unwrap() > 300, "{r}");
        assert!(r["weight_updates"].as_u64().unwrap() > 0 && r["policy_version"].as_u64().unwrap() > 0, "{r}");
        // It timed the broadcasts it loaded and measured its own CPU.
        let lat = &r["weight_latency"];
        assert!(lat["count"].as_u64().unwrap() > 0, "{r}");
        let (p50, p99, max) =
            (lat["p50_us"].as_f64().unwrap(), lat["p99_us"].as_f64().unwrap(), lat["max_us"].as_f64().unwrap());
        assert!(0.0 < p50 && p50 <= p99 && p99 <= max && max < 10e6, "{r}");
        let (cpu, wall) = (r["cpu_s"].as_f64().unwrap(), r["wall_s"].as_f64().unwrap());
        assert!(cpu > 0.0 && wall > 0.0 && cpu <= wall * 1.2, "{r}");
    }
    let cpu = summary["cpu_s"].as_f64().unwrap();
    assert!(cpu > 0.0 && cpu <= summary["wall_s"].as_f64().unwrap() * 2.5, "{summary}");
    assert!(summary["weights_published"].as_u64().unwrap() > 1, "{summary}");
    // metrics.csv has episodes of every actor.
    let metrics = std::fs::read_to_string(Path::new(&out).join("metrics.csv")).unwrap();
    for i in 0..3 {
        assert!(
            metrics.lines().skip(1).any(|l| l.split(',').nth(1) == Some(&i.to_string())),
            "no episode of actor {i}"
        );
    }
    // The replay ratio (1 update per step once 1000 transitions are stored) is exact.
    let updates = summary["updates"].as_u64().unwrap();
    assert_eq!(updates, received - 999, "{updates} updates for {received} transitions");
}

/// Ape-X over shared memory: the actors compute priorities (the wire config tells
/// them to, with γ), the learner takes every transition (none malformed), builds
/// 3-step returns per actor stream and trains a dueling network with prioritized
/// replay; the replay ratio holds for what the windows have completed.
#[test]
fn an_apex_run_over_shared_memory_trains_on_actor_priorities() {
    let dir = TempDir::new("apex");
    let run_id = unique_run_id("apex");
    let out = dir.join("run");
    let apex =
        ["--env-steps", "5000", "--eval-every", "0", "--per", "--per-init", "actor", "--n-step", "3", "--dueling"];
    let learner = Proc::spawn("learner", &learner_args(&run_id, &out, "2", &apex));
    let actors: Vec<Proc> =
        (0..2).map(|i| Proc::spawn("actor", &["--run-id", &run_id, "--index", &i.to_string()])).collect();
    let (status, _) = learner.wait(T);
    assert!(status.success(), "learner failed");
    for a in actors {
        let (status, _) = a.wait(Duration::from_secs(10));
        assert!(status.success(), "actor failed");
    }
    let summary = read_json(&Path::new(&out).join("summary.json"));
    assert_eq!((summary["malformed_batches"].as_u64(), summary["malformed_transitions"].as_u64()), (Some(0), Some(0)));
    assert_eq!(
        (summary["per"].as_bool(), summary["n_step"].as_u64(), summary["dueling"].as_bool()),
        (Some(true), Some(3), Some(true))
    );
    assert_eq!(summary["nstep_dropped"], 0, "no gaps on a healthy run: {summary}");
    let received = summary["transitions_received"].as_u64().unwrap();
    let updates = summary["updates"].as_u64().unwrap();
    // Each actor's window holds back at most 2 steps; training starts at the 1000th stored.
    assert!((received - 999 - 4..=received - 999).contains(&updates), "{updates} updates for {received} received");
    let ck = Path::new(&out).join("checkpoint.bin");
    let res = integration_tests::run("learner", &["eval", "--checkpoint", ck.to_str().unwrap(), "--episodes", "2"]);
    assert!(res.status.success(), "{}", String::from_utf8_lossy(&res.stderr));
}

#[test]
fn collect_only_takes_transitions_in_but_never_trains() {
    let dir = TempDir::new("collect");
    let run_id = unique_run_id("collect");
    let out = dir.join("run");
    let learner =
        Proc::spawn("learner", &learner_args(&run_id, &out, "2", &["--collect-only", "--max-seconds", "1.5"]));
    let actors: Vec<Proc> =
        (0..2).map(|i| Proc::spawn("actor", &["--run-id", &run_id, "--index", &i.to_string()])).collect();
    assert!(learner.wait(T).0.success(), "learner failed");
    let sent: u64 = actors
        .into_iter()
        .map(|a| {
            let (status, stdout) = a.wait(Duration::from_secs(10));
            assert!(status.success(), "actor failed");
            let r: serde_json::Value = serde_json::from_str(stdout.trim()).expect("actor report");
            // Only the initial weights were ever there to load.
            assert_eq!(r["policy_version"], 0, "{r}");
            r["transitions_sent"].as_u64().unwrap()
        })
        .sum();
    let summary = read_json(&Path::new(&out).join("summary.json"));
    assert_eq!(summary["updates"], 0, "{summary}");
    assert_eq!(summary["weights_published"], 1, "{summary}");
    assert_eq!(summary["transitions_received"].as_u64(), Some(sent));
    // Far more than training would allow in the same time: the learner only stores.
    assert!(sent > 20_000, "{sent} transitions in 1.5 s");
}

#[test]
fn late_actor_gets_the_latest_weights_at_once() {
    let dir = TempDir::new("late");
    let run_id = unique_run_id("late");
    let out = dir.join("run");
    let learner =
        Proc::spawn("learner", &learner_args(&run_id, &out, "2", &["--env-steps", "8000", "--eval-every", "0"]));
    let early = Proc::spawn("actor", &["--run-id", &run_id, "--index", "0"]);
    // Let the learner train on actor 0's data for a while before actor 1 joins.
    let metrics = Path::new(&out).join("metrics.csv");
    let start = Instant::now();
    while std::fs::read_to_string(&metrics).map_or(0, |m| m.lines().count()) < 80 {
        assert!(start.elapsed() < Duration::from_secs(60), "learner made no progress");
        std::thread::sleep(Duration::from_millis(20));
    }
    let late = Proc::spawn("actor", &["--run-id", &run_id, "--index", "1"]);
    assert!(learner.wait(T).0.success());
    let (s0, _) = early.wait(Duration::from_secs(10));
    let (s1, report) = late.wait(Duration::from_secs(10));
    assert!(s0.success() && s1.success());
    let report: serde_json::Value = serde_json::from_str(report.trim()).unwrap();
    // The late actor started from the learner's current weights, not version 0.
    assert!(report["first_policy_version"].as_u64().unwrap() > 0, "{report}");
}

#[test]
fn idle_processes_do_not_spin() {
    // An actor waiting for a learner, and a learner waiting for actors, both block.
    let run_id = unique_run_id("idle");
    let dir = TempDir::new("idle");
    let out = dir.join("run");
    let actor = Proc::spawn("actor", &["--run-id", &format!("{run_id}-none"), "--connect-timeout", "5"]);
    let learner =
        Proc::spawn("learner", &learner_args(&run_id, &out, "1", &["--max-seconds", "4", "--eval-every", "0"]));
    std::thread::sleep(Duration::from_millis(800));
    let (a0, l0) = (actor.cpu_seconds(), learner.cpu_seconds());
    std::thread::sleep(Duration::from_secs(2));
    let (a1, l1) = (actor.cpu_seconds(), learner.cpu_seconds());
    assert!(a1 - a0 <= 0.05, "waiting actor used {:.2}s CPU in 2s", a1 - a0);
    assert!(l1 - l0 <= 0.1, "idle learner used {:.2}s CPU in 2s", l1 - l0);
    let (status, _) = learner.wait(T);
    assert!(status.success());
    let (status, _) = actor.wait(T);
    assert!(!status.success(), "an actor with no learner must fail");
}

#[test]
fn actor_without_learner_fails_clearly() {
    let out = std::process::Command::new(integration_tests::bin("actor"))
        .args(["--run-id", &unique_run_id("nolearner"), "--connect-timeout", "0.5"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no learner") && !err.contains("panicked"), "{err}");
}

#[test]
fn actor_timeouts_outside_a_duration_exit_2_naming_the_flag() {
    for (flag, v) in [("--connect-timeout", "1e30"), ("--learner-timeout", "0"), ("--wait-for-learner", "NaN")] {
        let out = std::process::Command::new(integration_tests::bin("actor"))
            .args(["--run-id", "r", &format!("{flag}={v}")])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{flag} {v}: {err}");
        assert!(err.contains(&format!("for {flag}: seconds > 0")) && !err.contains("panicked"), "{err}");
    }
}

#[test]
fn mismatched_actor_is_refused_naming_both_values() {
    let run_id = unique_run_id("mismatch");
    let dir = TempDir::new("mismatch");
    let out = dir.join("run");
    let learner = Proc::spawn(
        "learner",
        &learner_args(&run_id, &out, "1", &["--max-seconds", "20", "--eval-every", "0", "--frames", "2"]),
    );
    let res = std::process::Command::new(integration_tests::bin("actor"))
        .args(["--run-id", &run_id, "--index", "0", "--frames", "3"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&res.stderr);
    assert!(!res.status.success());
    assert!(err.contains("frames") && err.contains('3') && err.contains('2'), "{err}");
    let res = std::process::Command::new(integration_tests::bin("actor"))
        .args(["--run-id", &run_id, "--index", "0", "--frames", "2", "--hidden", "32"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&res.stderr);
    assert!(!res.status.success());
    assert!(err.contains("8-32-2") && err.contains("8-64-64-2"), "{err}");
    learner.interrupt();
    let (status, _) = learner.wait(T);
    assert!(status.success(), "learner should stop cleanly on SIGINT");
}

#[test]
fn train_script_stops_every_child_on_ctrl_c() {
    use std::os::unix::process::CommandExt;
    let dir = TempDir::new("sigint");
    let out = dir.join("run");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    // Its own process group, signalled as a whole: what Ctrl-C in a terminal does.
    let mut child = std::process::Command::new(root.join("scripts/train.sh"))
        .env(NO_BUILD, "1")
        .args(["--actors", "2", "--max-seconds", "120", "--quiet", "--out", &out])
        .process_group(0)
        .spawn()
        .unwrap();
    // Wait until the learner has written its config (the run is up), then interrupt.
    let start = Instant::now();
    while !Path::new(&out).join("config.json").exists() {
        assert!(start.elapsed() < Duration::from_secs(60), "train.sh did not start");
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs(2));
    let _ = std::process::Command::new("kill").args(["-s", "INT", "--", &format!("-{}", child.id())]).status();
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(20), "train.sh did not stop");
        std::thread::sleep(Duration::from_millis(50));
    }
    // No learner or actor of this run is left, and the learner finished its files.
    std::thread::sleep(Duration::from_millis(300));
    let ps = std::process::Command::new("ps").args(["-eo", "args"]).output().unwrap();
    let left: Vec<String> =
        String::from_utf8_lossy(&ps.stdout).lines().filter(|l| l.contains(&out)).map(String::from).collect();
    assert!(left.is_empty(), "left running: {left:?}");
    let summary = read_json(&Path::new(&out).join("summary.json"));
    assert_eq!(summary["stop_reason"], "signal");
    assert_eq!(summary["transitions_dropped"], 0);
}

#[test]
fn train_script_solves_cartpole() {
    let dir = TempDir::new("solve");
    let out = dir.join("run");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let status = std::process::Command::new(root.join("scripts/train.sh"))
        .env(NO_BUILD, "1")
        .args([
            "--actors",
            "2",
            "--until-solved",
            "--env-steps",
            "150000",
            "--eval-every",
            "2500",
            "--quiet",
            "--out",
            &out,
        ])
        .status()
        .unwrap();
    assert!(status.success());
    let summary = read_json(&Path::new(&out).join("summary.json"));
    eprintln!("solved at {} env steps, {} s", summary["solved_at_env_steps"], summary["solved_at_s"]);
    assert!(summary["solved_at_env_steps"].as_u64().is_some_and(|s| s <= 150_000), "{summary}");
    assert_eq!(summary["transitions_dropped"], 0);
    assert!(Path::new(&out).join("learning_curve.png").exists());
    // The checkpoint holds the policy that passed: far above a random policy's ~20.
    let ck = Path::new(&out).join("checkpoint.bin");
    let res = integration_tests::run("learner", &["eval", "--checkpoint", ck.to_str().unwrap()]);
    assert!(res.status.success());
    let v: serde_json::Value = serde_json::from_slice(&res.stdout).unwrap();
    assert!(v["mean_return"].as_f64().unwrap() >= 200.0, "{v}");
}

#[test]
fn two_runs_at_once_never_see_each_others_data() {
    // Same actor indices, same seed, one machine: only the run id tells them apart.
    let dir = TempDir::new("iso");
    let runs: Vec<(String, String)> =
        (0..2).map(|k| (unique_run_id(&format!("iso{k}")), dir.join(&format!("run{k}")))).collect();
    let steps = ["3000", "5000"];
    let learners: Vec<Proc> = runs
        .iter()
        .zip(steps)
        .map(|((id, out), n)| {
            Proc::spawn("learner", &learner_args(id, out, "2", &["--env-steps", n, "--eval-every", "0"]))
        })
        .collect();
    let actors: Vec<Vec<Proc>> = runs
        .iter()
        .map(|(id, _)| (0..2).map(|i| Proc::spawn("actor", &["--run-id", id, "--index", &i.to_string()])).collect())
        .collect();
    for l in learners {
        assert!(l.wait(T).0.success(), "learner failed");
    }
    for ((id, out), group) in runs.iter().zip(actors) {
        let sent: u64 = group
            .into_iter()
            .map(|a| {
                let (status, stdout) = a.wait(Duration::from_secs(10));
                assert!(status.success(), "actor of {id} failed");
                let r: serde_json::Value = serde_json::from_str(stdout.trim()).expect("actor report");
                r["transitions_sent"].as_u64().unwrap()
            })
            .sum();
        let summary = read_json(&Path::new(out).join("summary.json"));
        // Every transition a run's learner took in came from its own two actors, and none was lost.
        assert_eq!(summary["transitions_received"].as_u64(), Some(sent), "{id}: {summary}");
        assert_eq!(summary["transitions_dropped"], 0, "{id}");
        assert_eq!(summary["malformed_batches"], 0, "{id}");
        assert_eq!(summary["actors"], 2, "{id}");
    }
    // The two runs stopped at their own budgets.
    let r0 = read_json(&Path::new(&runs[0].1).join("summary.json"))["env_steps"].as_u64().unwrap();
    let r1 = read_json(&Path::new(&runs[1].1).join("summary.json"))["env_steps"].as_u64().unwrap();
    assert!((3000..4000).contains(&r0) && (5000..6000).contains(&r1), "{r0} {r1}");
}

#[test]
fn actors_notice_a_killed_learner_and_exit_saying_so() {
    let dir = TempDir::new("gone");
    let run_id = unique_run_id("gone");
    let out = dir.join("run");
    let mut learner =
        Proc::spawn("learner", &learner_args(&run_id, &out, "1", &["--env-steps", "10000000", "--eval-every", "0"]));
    let actor = std::process::Command::new(integration_tests::bin("actor"))
        .args(["--run-id", &run_id, "--index", "0"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the actor's episodes reach the learner, then SIGKILL the learner.
    let metrics = Path::new(&out).join("metrics.csv");
    let start = Instant::now();
    while std::fs::read_to_string(&metrics).map_or(0, |m| m.lines().count()) < 5 {
        assert!(start.elapsed() < Duration::from_secs(60), "no episodes arrived");
        std::thread::sleep(Duration::from_millis(20));
    }
    learner.child.kill().unwrap();
    let _ = learner.child.wait();
    let killed = Instant::now();
    let mut actor = actor;
    let status = loop {
        if let Some(s) = actor.try_wait().unwrap() {
            break s;
        }
        // The heartbeat timeout is 1.5 s; allow for a loaded machine.
        assert!(killed.elapsed() < Duration::from_secs(6), "the actor did not notice the learner was gone");
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut err = String::new();
    std::io::Read::read_to_string(&mut actor.stderr.take().unwrap(), &mut err).unwrap();
    assert!(!status.success());
    assert!(err.contains("learner stopped answering") && !err.contains("panicked"), "{err}");
    // The killed learner's shared memory is removed by the next cleanup.
    let cleanup = integration_tests::run("actor", &["--cleanup"]);
    assert!(cleanup.status.success());
}

#[test]
fn a_run_id_left_behind_by_killed_processes_can_be_used_again() {
    let dir = TempDir::new("stale");
    let run_id = unique_run_id("stale");
    let out = dir.join("first");
    let mut learner =
        Proc::spawn("learner", &learner_args(&run_id, &out, "1", &["--env-steps", "10000000", "--eval-every", "0"]));
    let mut actor = Proc::spawn("actor", &["--run-id", &run_id, "--index", "0"]);
    let metrics = Path::new(&out).join("metrics.csv");
    let start = Instant::now();
    while std::fs::read_to_string(&metrics).map_or(0, |m| m.lines().count()) < 5 {
        assert!(start.elapsed() < Duration::from_secs(60), "no episodes arrived");
        std::thread::sleep(Duration::from_millis(20));
    }
    // Both die without a chance to clean up (SIGKILL), leaving their shared memory.
    actor.child.kill().unwrap();
    learner.child.kill().unwrap();
    let _ = (actor.child.wait(), learner.child.wait());
    // A new run with the same id starts normally: creating its nodes removes the dead ones' files.
    let again = dir.join("second");
    let learner =
        Proc::spawn("learner", &learner_args(&run_id, &again, "1", &["--env-steps", "3000", "--eval-every", "0"]));
    let actor = Proc::spawn("actor", &["--run-id", &run_id, "--index", "0"]);
    assert!(learner.wait(T).0.success(), "the second learner failed on the stale run id");
    assert!(actor.wait(Duration::from_secs(10)).0.success());
    let summary = read_json(&Path::new(&again).join("summary.json"));
    assert!(summary["transitions_received"].as_u64().unwrap() >= 3000, "{summary}");
    assert_eq!(summary["transitions_dropped"], 0);
}

/// Without replay every transition is trained on exactly once, also when a received
/// batch (16 transitions here) does not divide the minibatch (20): the learner took
/// whole batches in after its 20-transition store filled and overwrote transitions
/// it had never trained on.
#[test]
fn no_replay_trains_on_every_received_transition_once() {
    let dir = TempDir::new("no-replay");
    let run_id = unique_run_id("no-replay");
    let out = dir.join("run");
    let extra = [
        "--no-replay",
        "--batch",
        "20",
        "--send-batch",
        "16",
        "--env-steps",
        "4000",
        "--eval-every",
        "0",
        "--n-step",
        "1",
    ];
    // The actors first: they wait for the learner, so both join at its first round of
    // serving late joiners. Started after it, one could join only after a run this
    // short was over (seen once in CI under load: it then timed out waiting for weights).
    let actors: Vec<Proc> =
        (0..2).map(|i| Proc::spawn("actor", &["--run-id", &run_id, "--index", &i.to_string()])).collect();
    let learner = Proc::spawn("learner", &learner_args(&run_id, &out, "2", &extra));
    let (status, _) = learner.wait(T);
    assert!(status.success(), "learner failed");
    for a in actors {
        assert!(a.wait(Duration::from_secs(10)).0.success(), "actor failed");
    }
    let s = read_json(&Path::new(&out).join("summary.json"));
    let received = s["transitions_received"].as_u64().unwrap();
    assert!(received >= 4000, "{s}");
    assert_eq!(s["skipped_transitions"], 0, "{s}");
    // One update per 20 transitions taken in, each in exactly one update.
    assert_eq!(s["updates"].as_u64().unwrap(), received / 20, "{s}");
}

/// Reads a stack record: one line per transition (see `shared::frames::StackRecord`).
fn record(path: &Path) -> Vec<String> {
    std::fs::read_to_string(path).map(|s| s.lines().map(str::to_string).collect()).unwrap_or_default()
}

/// The frame stacks the learner rebuilds from single states are, bit for bit, the
/// stacks the actors' policies acted on: 3 actors, 4 frames, across episode ends and
/// an actor killed and restarted on its index.
#[test]
fn learner_rebuilds_the_stacks_the_actors_acted_on_bit_for_bit() {
    let dir = TempDir::new("stacks");
    let run_id = unique_run_id("stacks");
    let out = dir.join("run");
    let learner_rec = dir.join("learner.rec");
    let extra = ["--frames", "4", "--env-steps", "9000", "--eval-every", "0", "--stack-record", &learner_rec];
    let learner = Proc::spawn("learner", &learner_args(&run_id, &out, "3", &extra));
    let actor = |i: usize, rec: &str| {
        Proc::spawn("actor", &["--run-id", &run_id, "--index", &i.to_string(), "--stack-record", rec])
    };
    let recs: Vec<String> = ["a0", "a1", "a2", "a1-restarted"].iter().map(|r| dir.join(r)).collect();
    let mut actors: Vec<Proc> = (0..3).map(|i| actor(i, &recs[i])).collect();
    // Kill actor 1 once it has acted a while, and start it again on its index.
    let start = Instant::now();
    while record(Path::new(&recs[1])).len() < 1500 {
        assert!(start.elapsed() < T, "actor 1 did not act");
        std::thread::sleep(Duration::from_millis(10));
    }
    actors[1].child.kill().unwrap();
    actors[1].child.wait().unwrap();
    let killed: std::collections::HashSet<String> = record(Path::new(&recs[1])).into_iter().collect();
    actors.push(actor(1, &recs[3]));
    let (status, _) = learner.wait(T);
    assert!(status.success(), "learner failed");
    for (k, a) in actors.into_iter().enumerate().filter(|(k, _)| *k != 1) {
        assert!(a.wait(Duration::from_secs(10)).0.success(), "actor process {k} failed");
    }

    let learned = record(Path::new(&learner_rec));
    let acted: std::collections::HashSet<String> = recs.iter().flat_map(|r| record(Path::new(r))).collect();
    let s = read_json(&Path::new(&out).join("summary.json"));
    assert_eq!(s["skipped_transitions"], 0, "{s}");
    assert_eq!(s["actor_restarts"], 1, "{s}");
    // One line per stored transition, and every one is a stack an actor acted on.
    assert_eq!(learned.len() as u64, s["transitions_received"].as_u64().unwrap());
    for line in &learned {
        assert!(acted.contains(line), "the learner stored a stack no actor acted on: {line}");
    }
    // What the learner never got is the killed process's unsent tail, no more.
    let learned: std::collections::HashSet<&String> = learned.iter().collect();
    let missing: Vec<&String> = acted.iter().filter(|l| !learned.contains(l)).collect();
    assert!(missing.iter().all(|l| killed.contains(*l)), "a live actor's transitions were lost");
    assert!(missing.len() <= 256, "{} of the killed actor's transitions missing", missing.len());
    // The comparison covered what it must: four processes, many episode starts of
    // each (stacks reset), and full 4-frame histories.
    let processes: std::collections::HashSet<&str> = learned.iter().map(|l| l.split(',').next().unwrap()).collect();
    assert_eq!(processes.len(), 4, "{processes:?}");
    let starts = learned.iter().filter(|l| l.split(',').nth(2) == Some("0")).count();
    let deep = learned.iter().filter(|l| l.split(',').nth(2).unwrap().parse::<u32>().unwrap() >= 3).count();
    assert!(starts > 40 && deep > 1000, "{starts} episode starts, {deep} stacks of 4 distinct steps");
}

/// Vectorized actors over shared memory: 2 actors with 4 environments each (one told
/// `--envs 4`, one taking the learner's value), 2 stacked frames, Ape-X ε over the 8
/// streams, actor priorities and 3-step returns. Every transition is taken in (none
/// malformed, no stack skipped, no n-step window broken), the accounting is exact, each
/// actor stepped its envs in lockstep, and an actor told another env count is refused
/// naming both.
#[test]
fn vectorized_actors_send_one_stream_per_env() {
    let dir = TempDir::new("envs");
    let run_id = unique_run_id("envs");
    let out = dir.join("run");
    let flags = [
        "--env-steps",
        "8000",
        "--eval-every",
        "0",
        "--envs-per-actor",
        "4",
        "--frames",
        "2",
        "--epsilon-apex",
        "--per",
        "--per-init",
        "actor",
        "--n-step",
        "3",
    ];
    let learner = Proc::spawn("learner", &learner_args(&run_id, &out, "2", &flags));
    let refused = std::process::Command::new(integration_tests::bin("actor"))
        .args(["--run-id", &run_id, "--index", "1", "--envs", "2"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(3), "{err}");
    assert!(err.contains("envs per actor") && err.contains('2') && err.contains('4'), "{err}");
    let actors = [
        Proc::spawn("actor", &["--run-id", &run_id, "--index", "0", "--envs", "4"]),
        Proc::spawn("actor", &["--run-id", &run_id, "--index", "1"]),
    ];
    let (status, _) = learner.wait(T);
    assert!(status.success(), "learner failed");
    let mut sent = 0;
    for a in actors {
        let (status, stdout) = a.wait(Duration::from_secs(10));
        assert!(status.success(), "actor failed");
        let r: serde_json::Value = serde_json::from_str(stdout.trim()).expect("actor report");
        let steps = r["env_steps"].as_u64().unwrap();
        assert!(steps > 1000 && steps.is_multiple_of(4), "lockstep: {r}");
        sent += r["transitions_sent"].as_u64().unwrap();
    }
    let summary = read_json(&Path::new(&out).join("summary.json"));
    for field in
        ["malformed_batches", "malformed_transitions", "skipped_transitions", "nstep_dropped", "transitions_dropped"]
    {
        assert_eq!(summary[field], 0, "{field}: {summary}");
    }
    let received = summary["transitions_received"].as_u64().unwrap();
    assert_eq!((summary["transitions_sent"].as_u64(), received), (Some(sent), sent));
    // Each of the 8 streams' windows holds back at most 2 steps; training starts at the 1000th stored.
    let updates = summary["updates"].as_u64().unwrap();
    assert!((received - 999 - 16..=received - 999).contains(&updates), "{updates} updates for {received} received");
    // Ape-X ε over 8 streams: each actor's episodes show its envs' distinct ε values.
    let metrics = std::fs::read_to_string(Path::new(&out).join("metrics.csv")).unwrap();
    let eps: std::collections::HashSet<&str> = metrics.lines().skip(1).filter_map(|l| l.split(',').nth(5)).collect();
    assert!(eps.len() >= 6, "ε of most of the 8 streams: {eps:?}");
}
