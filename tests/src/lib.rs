//! Harness for the end-to-end tests in `tests/tests/`: locating the workspace's
//! built binaries and scratch directories that clean up after themselves.
//!
//! The binaries are built by `cargo test --workspace` because each binary crate
//! carries an integration test of its own; this harness finds them next to the
//! test executable (`target/<profile>/`).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicU64, Ordering};

/// Path of a workspace binary (`learner`, `actor`, `cartpole-replay`).
///
/// # Panics
/// If it has not been built (run the tests with `cargo test --workspace`).
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> → target/<profile>/<name>
    let dir = exe.parent().and_then(Path::parent).expect("target dir");
    let path = dir.join(name);
    assert!(path.exists(), "{} not built: run `cargo test --workspace --release`", path.display());
    path
}

/// Runs `name` with `args` and returns its output.
pub fn run(name: &str, args: &[&str]) -> Output {
    Command::new(bin(name)).args(args).output().expect("spawn binary")
}

/// A scratch directory, unique per process and call, removed on drop.
#[derive(Debug)]
pub struct TempDir(PathBuf);

impl TempDir {
    /// A fresh empty directory named after `tag`.
    pub fn new(tag: &str) -> Self {
        static COUNTER: AtomicU64 = AtomicU64::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let nanos =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.subsec_nanos()).unwrap_or(0);
        let p = std::env::temp_dir().join(format!("zc-dqn-test-{tag}-{}-{n}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&p).expect("create temp dir");
        Self(p)
    }

    /// Its path.
    pub fn path(&self) -> &Path {
        &self.0
    }

    /// A path inside it, as a string for command lines.
    pub fn join(&self, name: &str) -> String {
        self.0.join(name).to_string_lossy().into_owned()
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Reads a JSON file.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("parse {}: {e}", path.display()))
}

/// A run id no other test or run uses.
pub fn unique_run_id(tag: &str) -> String {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let nanos =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.subsec_nanos()).unwrap_or(0);
    format!("test-{tag}-{}-{n}-{nanos}", std::process::id())
}

/// A spawned process that is killed if the test drops it still running.
#[derive(Debug)]
pub struct Proc {
    /// The child.
    pub child: std::process::Child,
}

impl Proc {
    /// Spawns `name` with `args`, stdout piped, stderr inherited.
    pub fn spawn(name: &str, args: &[&str]) -> Self {
        let child = Command::new(bin(name))
            .args(args)
            .stdout(std::process::Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("spawn {name}: {e}"));
        Self { child }
    }

    /// Waits up to `timeout` for exit; returns the status and stdout. Panics on timeout (after killing it).
    pub fn wait(mut self, timeout: std::time::Duration) -> (std::process::ExitStatus, String) {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().expect("try_wait") {
                let mut out = String::new();
                if let Some(mut s) = self.child.stdout.take() {
                    use std::io::Read;
                    let _ = s.read_to_string(&mut out);
                }
                return (status, out);
            }
            if std::time::Instant::now() >= deadline {
                let _ = self.child.kill();
                panic!("process {} still running after {timeout:?}", self.child.id());
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    }

    /// CPU seconds (user + system) the process has used so far, from /proc.
    pub fn cpu_seconds(&self) -> f64 {
        let stat = std::fs::read_to_string(format!("/proc/{}/stat", self.child.id())).expect("read /proc stat");
        // Fields after the command name (which is in parentheses and may contain spaces).
        let rest = &stat[stat.rfind(')').expect("stat format") + 2..];
        let fields: Vec<&str> = rest.split_whitespace().collect();
        let ticks: f64 = fields[11].parse::<f64>().unwrap() + fields[12].parse::<f64>().unwrap();
        // USER_HZ is 100 on Linux.
        ticks / 100.0
    }

    /// Sends SIGINT.
    pub fn interrupt(&self) {
        let _ = Command::new("kill").args(["-INT", &self.child.id().to_string()]).status();
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Collects a child's stderr on a thread (so it never blocks on a full pipe).
///
/// # Panics
/// If the child's stderr was not piped.
pub fn stderr_of(child: &mut std::process::Child) -> std::thread::JoinHandle<String> {
    let mut pipe = child.stderr.take().expect("stderr piped");
    std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut pipe, &mut s);
        s
    })
}

/// Waits up to `timeout` for `child` to exit.
///
/// # Panics
/// On timeout, after killing it.
pub fn wait_exit(child: &mut std::process::Child, timeout: std::time::Duration) -> std::process::ExitStatus {
    let start = std::time::Instant::now();
    loop {
        if let Some(s) = child.try_wait().expect("try_wait") {
            return s;
        }
        if start.elapsed() > timeout {
            let _ = child.kill();
            panic!("still running after {timeout:?}");
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

/// The python of the project's Python environment (`ZCDQN_PYTHON`, made by
/// `scripts/python_env.sh`: Gymnasium, ONNX Runtime, TensorBoard, the zcdqn package),
/// or `None` (the caller's test says so and passes), unless `ZCDQN_REQUIRE_PYTHON=1`
/// (`.ci/run`), which makes a missing one fail.
///
/// # Panics
/// If `ZCDQN_REQUIRE_PYTHON=1` and `ZCDQN_PYTHON` is not set.
pub fn python() -> Option<PathBuf> {
    match std::env::var_os("ZCDQN_PYTHON") {
        Some(p) => Some(PathBuf::from(p)),
        None if std::env::var("ZCDQN_REQUIRE_PYTHON").is_ok_and(|v| v == "1") => {
            panic!("ZCDQN_REQUIRE_PYTHON=1 but ZCDQN_PYTHON is not set: export ZCDQN_PYTHON=$(scripts/python_env.sh)")
        }
        None => {
            eprintln!("skipped: no Python environment (export ZCDQN_PYTHON=$(scripts/python_env.sh) to run it)");
            None
        }
    }
}

/// The workspace's root (the checkout).
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

/// The actor rows of a `learner top --once` frame, each as its 7 cells (actor, state,
/// env steps, steps/s, ε, version, restarts).
pub fn top_actor_rows(frame: &str) -> Vec<Vec<String>> {
    frame
        .lines()
        .map(|l| l.split_whitespace().map(str::to_string).collect::<Vec<_>>())
        .filter(|f| f.len() == 7 && f[0].parse::<u32>().is_ok())
        .collect()
}
