//! Faults with real processes: a killed actor, a killed learner, resuming a run,
//! and the shared memory's permissions. The tests of this file run one at a time (they
//! time the learner around a kill), each with its own run id and directory.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Scripts use the binaries `cargo test` built: their own `cargo build` selects
/// other features (no dev-dependencies) and would rebuild them under the test.
const NO_BUILD: &str = "ZCDQN_NO_BUILD";

use integration_tests::{read_json, stderr_of, unique_run_id, wait_exit, Proc, TempDir};

static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn train_sh(args: &[&str]) -> Child {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    Command::new(root.join("scripts/train.sh"))
        .env(NO_BUILD, "1")
        .args(args)
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn train.sh")
}

/// Pids of `parent`'s children named `name` whose command line contains `arg`.
fn children(parent: u32, name: &str, arg: &str) -> Vec<u32> {
    let out = Command::new("pgrep").args(["-P", &parent.to_string(), "-x", name]).output().unwrap();
    String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .filter_map(|p| p.parse().ok())
        .filter(|p| {
            let cmd = std::fs::read(format!("/proc/{p}/cmdline")).unwrap_or_default();
            String::from_utf8_lossy(&cmd).replace('\0', " ").contains(arg)
        })
        .collect()
}

fn sigkill(pid: u32) {
    assert!(Command::new("kill").args(["-KILL", &pid.to_string()]).status().unwrap().success());
}

/// metrics.csv rows as (wall_s, episode).
fn metrics(out: &str) -> Vec<(f64, u64)> {
    let text = std::fs::read_to_string(Path::new(out).join("metrics.csv")).unwrap_or_default();
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Some((f.first()?.parse().ok()?, f.get(2)?.parse().ok()?))
        })
        .collect()
}

fn wait_for_rows(out: &str, rows: usize, at_least: Duration) {
    let start = Instant::now();
    while metrics(out).len() < rows || start.elapsed() < at_least {
        assert!(start.elapsed() < Duration::from_secs(60), "training did not get going");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Episode numbers 0, 1, 2, … with none missing or repeated.
fn assert_episodes_continuous(out: &str) {
    let eps: Vec<u64> = metrics(out).iter().map(|r| r.1).collect();
    assert!(!eps.is_empty());
    for (i, e) in eps.iter().enumerate() {
        assert_eq!(*e, i as u64, "metrics.csv row {i} has episode {e}");
    }
}

/// The run's TensorBoard event file went on from the checkpoint as metrics.csv did:
/// one file, each episode's return once at its env step (metrics.csv's last column),
/// and no tag written twice for a step.
fn assert_events_go_on_as_metrics(out: &str) {
    use learner::tensorboard::{event_files, read_events};
    let files = event_files(Path::new(out)).unwrap();
    assert_eq!(files.len(), 1, "{files:?}");
    let events = read_events(&files[0]).unwrap();
    let text = std::fs::read_to_string(Path::new(out).join("metrics.csv")).unwrap();
    let csv: Vec<(u64, f32)> = text
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[8].parse().unwrap(), f[3].parse().unwrap())
        })
        .collect();
    let tb: Vec<(u64, f32)> = events
        .iter()
        .filter_map(|e| e.as_scalar().filter(|s| s.0 == "episode/return").map(|s| (e.step as u64, s.1)))
        .collect();
    assert_eq!(tb, csv, "episode/return in the event file against metrics.csv");
    let mut seen = std::collections::HashSet::new();
    for e in &events {
        if let Some((tag, _)) = e.as_scalar() {
            assert!(seen.insert((tag.to_string(), e.step)), "{tag} written twice at step {}", e.step);
        }
    }
}

fn json_lines(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{}: {e}: {l}", path.display())))
        .collect()
}

/// The learner's books add up, and every drop is of a process that died.
fn assert_books_exact(summary: &serde_json::Value) {
    let n = |k: &str| summary[k].as_u64().unwrap_or_else(|| panic!("{k} in {summary}"));
    assert_eq!(n("transitions_sent"), n("transitions_received") + n("transitions_dropped"), "{summary}");
    assert_eq!(n("transitions_dropped"), n("transitions_dropped_by_death"), "{summary}");
    assert_eq!(n("transitions_received"), n("env_steps"), "{summary}");
}

#[test]
fn a_killed_actor_is_restarted_and_rejoins_while_the_learner_trains_on() {
    let _one = serial();
    let dir = TempDir::new("actor-kill");
    let out = dir.join("run");
    let mut train =
        train_sh(&["--actors", "2", "--max-seconds", "12", "--checkpoint-every", "0", "--quiet", "--out", &out]);
    let err = stderr_of(&mut train);
    wait_for_rows(&out, 30, Duration::from_secs(3));
    let victim = children(train.id(), "actor", "--index 1");
    assert_eq!(victim.len(), 1, "actor 1 of train.sh: {victim:?}");
    let killed_at = metrics(&out).last().unwrap().0;
    sigkill(victim[0]);
    let status = wait_exit(&mut train, Duration::from_secs(60));
    let err = err.join().unwrap();
    assert!(status.success(), "train.sh failed: {err}");
    // The supervisor restarted it and the learner noticed both the death and the restart.
    assert!(err.contains("train.sh: actor 1 exited with status 137; restarting it"), "{err}");
    assert!(err.contains("learner: actor 1 died") || err.contains("learner: actor 1 restarted"), "{err}");
    let summary = read_json(&Path::new(&out).join("summary.json"));
    assert!(summary["actor_restarts"].as_u64() >= Some(1), "{summary}");
    assert!(summary["actor_deaths"].as_u64() >= Some(1), "{summary}");
    assert_books_exact(&summary);
    assert_episodes_continuous(&out);
    // The learner kept training: no gap of a second between episodes logged around the kill.
    let rows: Vec<f64> =
        metrics(&out).iter().map(|r| r.0).filter(|w| (killed_at..killed_at + 3.0).contains(w)).collect();
    assert!(rows.len() > 5, "few episodes after the kill: {rows:?}");
    let gap = rows.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    assert!(gap < 1.0, "the learner paused {gap:.2} s around the kill");
    // The restarted actor joined with the learner's current weights and went on with
    // its index's ε schedule (the killed one wrote no report).
    let reports = json_lines(&Path::new(&out).join("actor-1.json"));
    let last = reports.last().expect("a report of the restarted actor 1");
    assert!(last["first_policy_version"].as_u64() > Some(0), "{last}");
    assert!(last["first_step"].as_u64() > Some(0), "{last}");
}

#[test]
fn a_killed_learner_is_resumed_and_its_waiting_actors_rejoin_it() {
    let _one = serial();
    let dir = TempDir::new("learner-kill");
    let out = dir.join("run");
    let mut train = train_sh(&[
        "--actors",
        "2",
        "--wait-for-learner",
        "30",
        "--checkpoint-every",
        "1",
        "--max-seconds",
        "8",
        "--quiet",
        "--out",
        &out,
    ]);
    let err = stderr_of(&mut train);
    wait_for_rows(&out, 30, Duration::from_secs(3));
    let ck = Path::new(&out).join("checkpoint.bin");
    let start = Instant::now();
    while !ck.exists() {
        assert!(start.elapsed() < Duration::from_secs(30), "no checkpoint");
        std::thread::sleep(Duration::from_millis(50));
    }
    let learner = children(train.id(), "learner", "train");
    assert_eq!(learner.len(), 1);
    sigkill(learner[0]);
    let status = wait_exit(&mut train, Duration::from_secs(90));
    let err = err.join().unwrap();
    assert!(status.success(), "train.sh failed: {err}");
    assert!(err.contains("the learner died (exit 137); resuming it"), "{err}");
    assert!(err.contains("learner: resuming run"), "{err}");
    // Both actors noticed and joined the resumed learner (one process each, no restart).
    assert_eq!(err.matches("joining the learner of run").count(), 2, "{err}");
    for i in 0..2 {
        let reports = json_lines(&Path::new(&out).join(format!("actor-{i}.json")));
        assert_eq!(reports.len(), 1, "actor {i}: {reports:?}");
        assert_eq!(reports[0]["learner_reconnects"], 1, "{}", reports[0]);
    }
    let summary = read_json(&Path::new(&out).join("summary.json"));
    assert_eq!(summary["learner_resumes"], 1, "{summary}");
    assert_eq!(summary["transitions_dropped"], 0, "{summary}");
    assert_eq!(summary["actor_restarts"], 0, "{summary}");
    assert_books_exact(&summary);
    // metrics.csv goes on from the checkpoint: every episode once, as many as the run counts.
    assert_episodes_continuous(&out);
    assert_eq!(metrics(&out).len() as u64, summary["episodes"].as_u64().unwrap());
    assert_events_go_on_as_metrics(&out);
    // The logs' clock goes on too.
    let walls: Vec<f64> = metrics(&out).iter().map(|r| r.0).collect();
    assert!(walls.windows(2).all(|w| w[0] <= w[1] + 0.01), "wall clock went back in metrics.csv");
}

#[test]
fn train_script_resumes_a_finished_run_and_the_summary_covers_both_parts() {
    let _one = serial();
    let dir = TempDir::new("resume");
    let out = dir.join("run");
    let mut first = train_sh(&[
        "--actors",
        "1",
        "--env-steps",
        "4000",
        "--eval-every",
        "1000",
        // One stored transition per env step, so updates count env steps exactly below.
        "--n-step",
        "1",
        "--checkpoint-replay",
        "--quiet",
        "--out",
        &out,
    ]);
    let err = stderr_of(&mut first);
    assert!(wait_exit(&mut first, Duration::from_secs(90)).success(), "{}", err.join().unwrap());
    let before = read_json(&Path::new(&out).join("summary.json"));
    // With another actor count and a time budget counted from the resume.
    let mut second = train_sh(&["--resume", &out, "--actors", "2", "--max-seconds", "3", "--quiet"]);
    let err = stderr_of(&mut second);
    assert!(wait_exit(&mut second, Duration::from_secs(90)).success(), "{}", err.join().unwrap());
    let after = read_json(&Path::new(&out).join("summary.json"));
    let n = |s: &serde_json::Value, k: &str| s[k].as_u64().unwrap();
    assert_eq!(n(&after, "learner_resumes"), 1);
    assert!(n(&after, "updates") > n(&before, "updates"), "{before}\n{after}");
    assert!(n(&after, "env_steps") > n(&before, "env_steps"));
    assert!(n(&after, "episodes") > n(&before, "episodes"));
    assert_eq!(n(&after, "actors"), 2);
    // The replay buffer came back with the checkpoint (--checkpoint-replay): the resumed
    // learner trained on every new transition at once, with no refill before it.
    assert_eq!(
        n(&after, "updates") - n(&before, "updates"),
        n(&after, "env_steps") - n(&before, "env_steps"),
        "{before}\n{after}"
    );
    let (w0, w1) = (before["wall_s"].as_f64().unwrap(), after["wall_s"].as_f64().unwrap());
    assert!(w1 >= w0 + 2.9, "wall {w0} then {w1}");
    assert_books_exact(&after);
    assert_episodes_continuous(&out);
    assert_eq!(metrics(&out).len() as u64, n(&after, "episodes"));
    // evals.csv too: the evaluations of both parts, in order.
    let evals = std::fs::read_to_string(Path::new(&out).join("evals.csv")).unwrap();
    let steps: Vec<u64> = evals.lines().skip(1).map(|l| l.split(',').nth(1).unwrap().parse().unwrap()).collect();
    assert!(steps.windows(2).all(|w| w[0] <= w[1]), "{steps:?}");
    assert!(steps.last() > Some(&n(&before, "env_steps")), "{steps:?}");
    // A directory without a checkpoint is refused before anything starts.
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let mut bad = train_sh(&["--resume", &empty]);
    let err = stderr_of(&mut bad);
    assert_eq!(wait_exit(&mut bad, Duration::from_secs(60)).code(), Some(2));
    let err = err.join().unwrap();
    assert!(err.contains("--resume") && err.contains("no checkpoint.bin"), "{err}");
}

#[test]
fn shared_memory_of_a_run_is_private_to_its_user() {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let _one = serial();
    let dir = TempDir::new("perm");
    let run_id = unique_run_id("perm");
    let out = dir.join("run");
    let since = std::time::SystemTime::now() - Duration::from_secs(1);
    let learner = Proc::spawn(
        "learner",
        &["train", "--run-id", &run_id, "--actors", "1", "--out", &out, "--quiet", "--env-steps", "100000000"],
    );
    let actor = Proc::spawn("actor", &["--run-id", &run_id, "--index", "0"]);
    wait_for_rows(&out, 5, Duration::ZERO);
    let mut checked = 0;
    for root in ["/dev/shm", "/tmp/iceoryx2"] {
        let mut stack = vec![std::path::PathBuf::from(root)];
        while let Some(p) = stack.pop() {
            let Ok(entries) = std::fs::read_dir(&p) else { continue };
            for e in entries.flatten() {
                let (path, Ok(meta)) = (e.path(), e.metadata()) else { continue };
                if meta.is_dir() {
                    stack.push(path);
                    continue;
                }
                let name = path.to_string_lossy().into_owned();
                // The one machine-wide 16-byte counter iceoryx2 shares between all users.
                // SAFETY: `getuid` has no preconditions and cannot fail.
                let uid = unsafe { libc::getuid() };
                let ours = meta.uid() == uid && meta.modified().is_ok_and(|m| m >= since);
                if !name.contains("iox2_") || name.ends_with(".global_mgmt") || !ours {
                    continue;
                }
                let mode = meta.permissions().mode() & 0o777;
                assert_eq!(mode & 0o066, 0, "{name} is readable or writable by others: {mode:o}");
                checked += 1;
            }
        }
    }
    assert!(checked >= 10, "only {checked} iceoryx2 files of the live run found");
    learner.interrupt();
    let (status, _) = learner.wait(Duration::from_secs(30));
    assert!(status.success());
    assert!(actor.wait(Duration::from_secs(10)).0.success());
}

#[test]
fn soak_script_reports_exact_books_under_kills() {
    let _one = serial();
    let dir = TempDir::new("soak");
    let out = dir.join("soak");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let res = Command::new(root.join("scripts/soak.sh"))
        .env(NO_BUILD, "1")
        .args(["--minutes", "0.5", "--actor-kill-every", "4", "--learner-kill-every", "7", "--out", &out])
        .args(["--", "--checkpoint-every", "2"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&res.stderr);
    assert!(res.status.success(), "soak.sh failed: {err}");
    let soak = read_json(&Path::new(&out).join("soak.json"));
    let n = |k: &str| soak[k].as_u64().unwrap_or_else(|| panic!("{k} in {soak}"));
    assert!(n("actor_kills") >= 3, "{soak}");
    // Every kill was followed by a restart. An actor that ended on its own (another
    // exit status, seen once in CI on a loaded machine) is restarted too and counted
    // apart, with the supervisor's line for it, shown here.
    let others = std::fs::read_to_string(Path::new(&out).join("other_exits.txt")).unwrap_or_default();
    if n("actor_other_exits") > 0 {
        eprintln!("soak: actor exits other than the kills:\n{others}");
    }
    assert_eq!(n("actor_restarts_after_kill"), n("actor_kills"), "every killed actor was restarted: {soak} {others}");
    assert_eq!(n("actor_other_exits"), others.lines().count() as u64, "{soak}");
    assert_eq!(n("learner_kills"), 2, "{soak}");
    assert_eq!(n("learner_resumes"), 2, "{soak}");
    assert_eq!(n("transitions_dropped_otherwise"), 0, "{soak}");
    assert_eq!(n("transitions_sent"), n("transitions_received") + n("transitions_dropped"), "{soak}");
    assert!(n("learner_rss_kb_start") > 0 && n("learner_rss_kb_end") > 0, "{soak}");
    assert_episodes_continuous(&out);
    for f in ["soak.md", "rss.csv", "rss.png", "learning_curve.png"] {
        assert!(Path::new(&out).join(f).exists(), "no {f}");
    }
}

#[test]
fn malformed_batches_on_the_wire_are_counted_and_dropped() {
    use link::{ActorPorts, Names, SendHeader};
    use shared::transition::{Transition, TransitionMeta};
    let _one = serial();
    let dir = TempDir::new("malformed");
    let run_id = unique_run_id("malformed");
    let out = dir.join("run");
    let learner = Proc::spawn(
        "learner",
        &["train", "--run-id", &run_id, "--actors", "1", "--out", &out, "--quiet", "--env-steps", "3000"],
    );
    // A rogue writer on actor slot 1: a batch without an incarnation id, then one that
    // claims to be from actor 40, whose slot the learner never made.
    let names = Names::new(&run_id).unwrap();
    let (ports, _) = ActorPorts::open(&names, 1, Duration::from_secs(30)).unwrap();
    let mut link = ports.link;
    let t = Transition { meta: TransitionMeta::default(), start: None, obs: shared::obs::Obs::F32(&[0.0; 4]) };
    for (actor, incarnation) in [(1, 0), (40, 7)] {
        link.push(&t).unwrap();
        assert!(link.send(SendHeader { actor, incarnation, seq: 0, sent_total: 1, flags: 0 }).unwrap().0);
    }
    let actor = Proc::spawn("actor", &["--run-id", &run_id, "--index", "0"]);
    let (status, _) = learner.wait(Duration::from_secs(90));
    assert!(status.success());
    assert!(actor.wait(Duration::from_secs(10)).0.success());
    drop(link);
    let summary = read_json(&Path::new(&out).join("summary.json"));
    assert_eq!(summary["malformed_batches"], 2, "{summary}");
    // Neither was taken in or counted as sent: the books are the real actor's alone.
    assert_eq!(summary["actors"], 1, "{summary}");
    assert_books_exact(&summary);
    assert_eq!(summary["transitions_dropped"], 0, "{summary}");
}

#[test]
fn a_second_learner_for_a_live_run_id_is_refused_and_the_first_is_untouched() {
    let _one = serial();
    let dir = TempDir::new("dup");
    let run_id = unique_run_id("dup");
    let (first, second) = (dir.join("first"), dir.join("second"));
    let learner = Proc::spawn(
        "learner",
        &["train", "--run-id", &run_id, "--actors", "1", "--out", &first, "--quiet", "--env-steps", "4000"],
    );
    let start = Instant::now();
    while !Path::new(&first).join("config.json").exists() {
        assert!(start.elapsed() < Duration::from_secs(30), "the first learner did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    let res = integration_tests::run(
        "learner",
        &["train", "--run-id", &run_id, "--actors", "1", "--out", &second, "--quiet", "--env-steps", "4000"],
    );
    let err = String::from_utf8_lossy(&res.stderr);
    assert!(!res.status.success(), "a second learner started for a live run id");
    assert!(err.contains("another learner is serving run id") && !err.contains("panicked"), "{err}");
    // The first one still serves its actor to the end.
    let actor = Proc::spawn("actor", &["--run-id", &run_id, "--index", "0"]);
    assert!(learner.wait(Duration::from_secs(90)).0.success());
    assert!(actor.wait(Duration::from_secs(10)).0.success());
    let summary = read_json(&Path::new(&first).join("summary.json"));
    assert_eq!(summary["transitions_dropped"], 0, "{summary}");
    assert!(summary["env_steps"].as_u64() >= Some(4000), "{summary}");
}

#[test]
fn an_actor_waiting_for_a_learner_that_never_returns_gives_up_saying_so() {
    let _one = serial();
    let dir = TempDir::new("no-return");
    let run_id = unique_run_id("no-return");
    let out = dir.join("run");
    let mut learner = Proc::spawn(
        "learner",
        &["train", "--run-id", &run_id, "--actors", "1", "--out", &out, "--quiet", "--env-steps", "100000000"],
    );
    let mut actor = Command::new(integration_tests::bin("actor"))
        .args(["--run-id", &run_id, "--index", "0", "--wait-for-learner", "2"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let err = stderr_of(&mut actor);
    wait_for_rows(&out, 5, Duration::ZERO);
    learner.child.kill().unwrap();
    let _ = learner.child.wait();
    // 1.5 s to notice, 2 s of waiting, and slack for a loaded machine.
    let status = wait_exit(&mut actor, Duration::from_secs(20));
    let err = err.join().unwrap();
    assert!(!status.success());
    assert!(err.contains("waiting up to 2.0s"), "{err}");
    assert!(err.contains("no learner for run id") && !err.contains("panicked"), "{err}");
    assert!(integration_tests::run("actor", &["--cleanup"]).status.success());
}

fn launch_train(args: &[&str]) -> Child {
    Command::new(integration_tests::bin("launch"))
        .arg("train")
        .args(args)
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn launch")
}

/// The launcher's rules with real processes: an actor killed again after its last
/// allowed restart stops the run (exit 1); one that refuses to run stops it at once
/// with its status (2). The learner is stopped, and past the limit writes its files.
#[test]
fn the_launcher_stops_the_run_past_the_restart_limit_and_on_a_refusal() {
    let _one = serial();
    let dir = TempDir::new("launch-limit");
    let out = dir.join("run");
    let mut run =
        launch_train(&["--actors", "2", "--max-restarts", "1", "--max-seconds", "60", "--quiet", "--out", &out]);
    let err = stderr_of(&mut run);
    wait_for_rows(&out, 10, Duration::from_secs(1));
    let first = children(run.id(), "actor", "--index 1");
    assert_eq!(first.len(), 1, "{first:?}");
    sigkill(first[0]);
    // Restarted after the first backoff (0.5 s): a new process on index 1.
    let start = Instant::now();
    let second = loop {
        let now = children(run.id(), "actor", "--index 1");
        if now.len() == 1 && now != first {
            break now;
        }
        assert!(start.elapsed() < Duration::from_secs(10), "actor 1 was not restarted");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(start.elapsed() >= Duration::from_millis(400), "restarted before its backoff: {:?}", start.elapsed());
    sigkill(second[0]);
    let status = wait_exit(&mut run, Duration::from_secs(30));
    let err = err.join().unwrap();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("launch: actor 1 exited with status 137; restarting it in 0.5s (restart 1 in a row of at most 1)"),
        "{err}"
    );
    assert!(err.contains("launch: actor 1 died again (exit 137) after 1 restart(s) in a row, the --max-restarts limit; stopping the run"), "{err}");
    let summary = read_json(&Path::new(&out).join("summary.json"));
    assert_eq!(summary["stop_reason"], "signal", "{summary}");
    assert_books_exact(&summary);
    assert!(children(run.id(), "actor", "--index").is_empty(), "actors left running");

    let out = dir.join("refuse");
    let mut run =
        launch_train(&["--actors", "1", "--wait-for-learner", "-1", "--max-seconds", "60", "--quiet", "--out", &out]);
    let err = stderr_of(&mut run);
    let status = wait_exit(&mut run, Duration::from_secs(30));
    let err = err.join().unwrap();
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(err.contains("launch: actor 0 refused to run (exit 2); see its message above; stopping the run"), "{err}");
    assert!(err.contains("--wait-for-learner"), "the actor's own message: {err}");
}

/// `learner top --once` against a live run of 3 actors, one of them killed and
/// restarted by the launcher: the frame shows every actor alive, the restart on the
/// killed one's row, and the learner's numbers. Attaching twice shows it detaches.
#[test]
fn learner_top_shows_a_live_run_and_the_restart_of_a_killed_actor() {
    let _one = serial();
    let dir = TempDir::new("top");
    let out = dir.join("run");
    let run_id = unique_run_id("top");
    let mut train = train_sh(&["--actors", "3", "--run-id", &run_id, "--max-seconds", "10", "--quiet", "--out", &out]);
    let err = stderr_of(&mut train);
    wait_for_rows(&out, 10, Duration::from_secs(1));
    let top = || {
        let o = Command::new(integration_tests::bin("learner"))
            .args(["top", "--run-id", &run_id, "--once"])
            .output()
            .expect("run learner top");
        assert!(o.status.success(), "learner top failed: {}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let rows = integration_tests::top_actor_rows;
    let first = top();
    assert_eq!(rows(&first).len(), 3, "{first}");
    assert!(rows(&first).iter().all(|r| r[1] == "alive" && r[6] == "0"), "{first}");
    let actor = children(train.id(), "actor", "--index 1");
    assert_eq!(actor.len(), 1);
    sigkill(actor[0]);
    // The launcher restarts it (backoff 0.5 s); the learner counts the new process.
    let start = Instant::now();
    let frame = loop {
        let frame = top();
        let r = rows(&frame);
        if r.len() == 3 && r[1][6] == "1" && r[1][1] == "alive" {
            break frame;
        }
        assert!(start.elapsed() < Duration::from_secs(20), "no restart shown: {frame}");
        std::thread::sleep(Duration::from_millis(250));
    };
    eprintln!("learner top --once:\n{frame}");
    let r = rows(&frame);
    assert!(r[0][6] == "0" && r[2][6] == "0", "{frame}");
    assert!(frame.contains("env steps") && frame.contains("replay ratio kept"), "{frame}");
    let status = wait_exit(&mut train, Duration::from_secs(60));
    let err = err.join().unwrap();
    assert!(status.success(), "train.sh failed: {err}");
    let summary = read_json(&Path::new(&out).join("summary.json"));
    assert_eq!(summary["actor_restarts"], 1, "{summary}");
    // What the status cost the learner, measured over the run.
    let (status_s, wall_s) = (summary["status_s"].as_f64().unwrap(), summary["wall_s"].as_f64().unwrap());
    eprintln!("status publishing: {status_s:.6} s of {wall_s:.1} s");
    assert!(status_s > 0.0, "{summary}");
}

/// Evaluations in an evaluator process (`--evaluator process`): the launcher starts
/// it and, when it is killed, restarts it; the restarted one plays the request in
/// flight, so evals.csv goes on and the run ends with its final evaluation.
#[test]
fn a_killed_evaluator_is_restarted_and_the_run_ends_with_its_evaluations() {
    let _one = serial();
    let dir = TempDir::new("evaluator");
    let out = dir.join("run");
    let mut run = launch_train(&[
        "--actors",
        "1",
        "--evaluator",
        "process",
        "--env-steps",
        "30000",
        "--eval-every",
        "1000",
        "--quiet",
        "--out",
        &out,
    ]);
    let err = stderr_of(&mut run);
    let evals = Path::new(&out).join("evals.csv");
    let rows = || std::fs::read_to_string(&evals).map_or(0, |t| t.lines().count().saturating_sub(1));
    let start = Instant::now();
    while rows() < 2 {
        assert!(start.elapsed() < Duration::from_secs(60), "no evaluations came");
        std::thread::sleep(Duration::from_millis(20));
    }
    let first = children(run.id(), "actor", "--evaluate");
    assert_eq!(first.len(), 1, "{first:?}");
    sigkill(first[0]);
    let at_kill = rows();
    let status = wait_exit(&mut run, Duration::from_secs(120));
    let err = err.join().unwrap();
    assert!(status.success(), "{err}");
    assert!(err.contains("launch: the evaluator exited with status 137; restarting it"), "{err}");
    assert!(err.contains("restarted the evaluator 1 time(s)"), "{err}");
    assert!(rows() > at_kill, "no evaluation after the kill ({at_kill} rows)");
    let summary = read_json(&Path::new(&out).join("summary.json"));
    assert!(summary["eval_mean_return"].as_f64().is_some_and(f64::is_finite), "{summary}");
    assert_books_exact(&summary);
    assert!(children(run.id(), "actor", "--evaluate").is_empty(), "the evaluator was left running");
}
