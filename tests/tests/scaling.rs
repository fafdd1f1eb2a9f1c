//! `scripts/scale_actors.sh` and `scripts/two_core.sh`: the sweep runs every mode,
//! writes its report, rejects bad flags, stops on Ctrl-C, and leaves no iceoryx2
//! files behind. The tests of this file run one at a time (they compare the machine's
//! iceoryx2 files before and after), and no other test binary runs beside them.

use std::collections::BTreeSet;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Scripts use the binaries `cargo test` built: their own `cargo build` selects
/// other features (no dev-dependencies) and would rebuild them under the test.
const NO_BUILD: &str = "ZCDQN_NO_BUILD";

use integration_tests::TempDir;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

/// Every iceoryx2 file on the machine: shared memory and service/node entries.
fn iceoryx_files() -> BTreeSet<PathBuf> {
    fn walk(dir: &Path, out: &mut BTreeSet<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else { return };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else {
                out.insert(p);
            }
        }
    }
    let mut files = BTreeSet::new();
    walk(Path::new("/tmp/iceoryx2"), &mut files);
    if let Ok(entries) = std::fs::read_dir("/dev/shm") {
        files.extend(entries.flatten().map(|e| e.path()).filter(|p| p.to_string_lossy().contains("iox2")));
    }
    files
}

fn assert_nothing_left(before: &BTreeSet<PathBuf>) {
    // Processes may still be deregistering for a moment after the script exits.
    let start = Instant::now();
    loop {
        let new: Vec<_> = iceoryx_files().difference(before).cloned().collect();
        if new.is_empty() {
            return;
        }
        assert!(start.elapsed() < Duration::from_secs(5), "iceoryx2 files left behind: {new:?}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn csv(path: &Path) -> (String, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines.next().expect("header").to_string();
    (header, lines.map(|l| l.split(',').map(str::to_string).collect()).collect())
}

#[test]
fn sweep_measures_every_mode_and_cleans_up() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let before = iceoryx_files();
    let dir = TempDir::new("sweep");
    let out = dir.join("sweep");
    let result = Command::new(root().join("scripts/scale_actors.sh"))
        .env(NO_BUILD, "1")
        .args(["--actors", "1 2", "--seconds", "1.5", "--out", &out])
        .output()
        .expect("run scale_actors.sh");
    let stdout = String::from_utf8_lossy(&result.stdout);
    assert!(result.status.success(), "{}\n{stdout}", String::from_utf8_lossy(&result.stderr));
    let out = Path::new(&out);
    let (header, rows) = csv(&out.join("scaling.csv"));
    assert_eq!(
        header,
        "mode,actors,env_steps_per_s,transitions_per_s,updates_per_s,mean_policy_lag,learner_cpu,actors_cpu"
    );
    let modes: Vec<(String, String)> = rows.iter().map(|r| (r[0].clone(), r[1].clone())).collect();
    let expected: Vec<(String, String)> =
        ["1", "2"].iter().flat_map(|n| ["local", "collect", "train"].map(|m| (m.to_string(), n.to_string()))).collect();
    assert_eq!(modes, expected);
    for r in &rows {
        let v: Vec<f64> = r[2..].iter().map(|x| x.parse().unwrap_or_else(|_| panic!("number in {r:?}"))).collect();
        let [steps, transitions, updates, _lag, learner_cpu, actors_cpu] = v[..] else { panic!("{r:?}") };
        assert!(steps > 1000.0 && actors_cpu > 0.0 && actors_cpu < 2.5, "{r:?}");
        match r[0].as_str() {
            "local" => assert!(transitions == 0.0 && updates == 0.0 && learner_cpu == 0.0, "{r:?}"),
            "collect" => assert!(transitions > 1000.0 && updates == 0.0 && learner_cpu > 0.0, "{r:?}"),
            _ => assert!(transitions > 100.0 && updates > 100.0 && learner_cpu > 0.0, "{r:?}"),
        }
    }
    // The table is printed and written; the plot is a PNG.
    let md = std::fs::read_to_string(out.join("scaling.md")).unwrap();
    assert!(md.contains("| collect | 2 |") && stdout.contains("| collect | 2 |"), "{stdout}");
    let png = std::fs::read(out.join("scaling.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG") && png.len() > 5000);
    let (bheader, brows) = csv(&out.join("broadcast.csv"));
    assert_eq!(bheader, "actors,layout,weights_published,loads,p50_us,p99_us,max_us");
    assert_eq!(brows.iter().map(|r| r[0].as_str()).collect::<Vec<_>>(), ["1", "2"]);
    // Every point's resident memory: the learner's (not in local mode) and its actors'.
    let (mheader, mrows) = csv(&out.join("memory.csv"));
    assert_eq!(
        mheader,
        "mode,actors,learner_peak_rss_mb,learner_anon_mb,learner_shmem_mb,actor_peak_rss_mb,actor_anon_mb,actor_shmem_mb"
    );
    assert_eq!(mrows.iter().map(|r| (r[0].clone(), r[1].clone())).collect::<Vec<_>>(), modes);
    for r in &mrows {
        let v: Vec<f64> = r[2..].iter().map(|x| x.parse().unwrap()).collect();
        let (learner_peak, actor_peak, actor_anon) = (v[0], v[3], v[4]);
        assert!(actor_peak >= actor_anon && actor_anon > 0.1 && actor_peak < 1000.0, "{r:?}");
        if r[0] == "local" {
            assert_eq!(learner_peak, 0.0, "{r:?}");
        } else {
            // The learner holds the replay buffer: more than an actor's private memory.
            assert!(learner_peak > actor_anon && v[1] > actor_anon && v[2] > 0.0, "{r:?}");
        }
    }
    assert!(md.contains("Memory (MB)"), "{md}");
    assert_nothing_left(&before);
}

#[test]
fn two_core_runs_the_sweep_under_limits_and_says_which() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let before = iceoryx_files();
    let dir = TempDir::new("two-core");
    let out = dir.join("sweep");
    let result = Command::new(root().join("scripts/two_core.sh"))
        .env(NO_BUILD, "1")
        .args(["--actors", "2", "--seconds", "1", "--out", &out])
        .output()
        .expect("run two_core.sh");
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(result.status.success(), "{stderr}");
    let limits = std::fs::read_to_string(Path::new(&out).join("limits.txt")).unwrap();
    assert!(limits.starts_with("taskset -c ") && stderr.contains(limits.trim()), "{limits} / {stderr}");
    let (_, rows) = csv(&Path::new(&out).join("scaling.csv"));
    assert_eq!(rows.len(), 3);
    // Two CPUs at most: the local actors cannot have used more than 2 cores.
    let local_cpu: f64 = rows[0][7].parse().unwrap();
    assert!(local_cpu <= 2.2, "{rows:?}");
    // The cgroup it made is gone.
    for base in ["/sys/fs/cgroup", "/sys/fs/cgroup/cpu"] {
        let left: Vec<_> = std::fs::read_dir(base)
            .into_iter()
            .flatten()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with("zcdqn-two-core-"))
            .collect();
        assert!(left.is_empty(), "cgroups left: {left:?}");
    }
    assert_nothing_left(&before);
}

#[test]
fn bad_flags_are_refused_with_the_flag_named() {
    let dir = TempDir::new("bad");
    for (args, needle) in [
        (vec!["--actors", "0"], "--actors"),
        (vec!["--actors", "two"], "--actors"),
        (vec!["--seconds", "x"], "--seconds"),
        (vec!["--seconds", "0"], "--seconds"),
        (vec!["--bogus"], "unknown flag '--bogus'"),
        (vec!["--modes", "fast"], "--modes"),
    ] {
        let mut all = args.clone();
        let out = dir.join("never");
        all.extend(["--out", &out]);
        let result =
            Command::new(root().join("scripts/scale_actors.sh")).env(NO_BUILD, "1").args(&all).output().unwrap();
        let stderr = String::from_utf8_lossy(&result.stderr);
        assert_eq!(result.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
    let empty = TempDir::new("empty-sweep");
    let result = Command::new(integration_tests::bin("learner"))
        .args(["scaling", "--dir", &empty.path().to_string_lossy()])
        .output()
        .unwrap();
    assert!(!result.status.success());
    assert!(String::from_utf8_lossy(&result.stderr).contains("no <mode>-<actors> run directories"));
}

#[test]
fn ctrl_c_stops_every_process_of_the_sweep() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let before = iceoryx_files();
    let dir = TempDir::new("sweep-int");
    let out = dir.join("sweep");
    let mut cmd = Command::new(root().join("scripts/scale_actors.sh"));
    cmd.env(NO_BUILD, "1")
        .args(["--actors", "2", "--seconds", "60", "--modes", "collect", "--out", &out])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0);
    // As in a terminal: SIGINT handled by default, even if this test runner was started
    // in the background (where the shell makes it ignored, and bash then cannot trap it).
    // SAFETY: `signal` is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            libc::signal(libc::SIGINT, libc::SIG_DFL);
            Ok(())
        });
    }
    let mut child = cmd.spawn().unwrap();
    let pgid = child.id().to_string();
    // Wait until the collect mode is running (its learner writes config.json), then Ctrl-C.
    let config = Path::new(&out).join("collect-2/config.json");
    let start = Instant::now();
    while !config.exists() {
        assert!(start.elapsed() < Duration::from_secs(150), "collect mode never started");
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_millis(500));
    Command::new("kill").args(["-s", "INT", "--", &format!("-{pgid}")]).status().unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(start.elapsed() < Duration::from_secs(20), "scale_actors.sh did not stop on SIGINT");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(!status.success());
    // No process of its group is left.
    let alive = Command::new("pgrep").args(["-g", &pgid]).output().unwrap();
    assert!(alive.stdout.is_empty(), "left running: {}", String::from_utf8_lossy(&alive.stdout));
    assert_nothing_left(&before);
}
