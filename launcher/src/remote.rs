//! `launch actors`: an actor host of a run whose learner is on another machine.
//! Starts `bridge --connect`, waits until it has joined the run (its `ready.json`
//! names the run id and the first actor index it was handed), starts N actors on
//! those indices, and ends with the bridge.

use std::path::{Path, PathBuf};
use std::process::Child;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use crate::plan::UsageError;
use crate::rules::shell_status;
use crate::supervise::Env;

/// The plan of an actor host.
#[derive(Debug, Clone, PartialEq)]
pub struct Host {
    /// The learner host's bridge: `tcp/HOST:PORT`.
    pub connect: String,
    /// Actors to run here.
    pub actors: u32,
    /// Ask for this first index (else the learner host's bridge hands one out).
    pub first_index: Option<u32>,
    /// The run id, if known.
    pub run_id: Option<String>,
    /// Where ready.json, bridge.json and actor-<i>.json go.
    pub out: PathBuf,
    /// `--link-timeout S` for the bridge.
    pub link_timeout: Option<String>,
    /// Flags for every actor.
    pub actor_args: Vec<String>,
}

impl Host {
    /// The plan of `launch actors ARGS`; `default_out` names the output directory.
    pub fn from_args(args: &[String], default_out: impl FnOnce() -> PathBuf) -> Result<Self, UsageError> {
        let (mut connect, mut actors, mut first, mut run_id, mut out, mut link_timeout) =
            (None, None, None, None, None, None);
        let mut actor_args = Vec::new();
        let mut it = args.iter();
        while let Some(a) = it.next() {
            let slot = match a.as_str() {
                "--connect" => &mut connect,
                "--actors" => &mut actors,
                "--first-index" => &mut first,
                "--run-id" => &mut run_id,
                "--out" => &mut out,
                "--link-timeout" => &mut link_timeout,
                _ => {
                    actor_args.push(a.clone());
                    continue;
                }
            };
            *slot = Some(it.next().ok_or_else(|| UsageError(format!("{a} needs a value")))?.clone());
        }
        let connect = connect
            .ok_or_else(|| UsageError("--connect tcp/HOST:PORT is required (the learner host's bridge)".into()))?;
        let actors = actors.as_deref().unwrap_or("");
        let actors = actors.parse::<u32>().ok().filter(|n| *n >= 1).ok_or_else(|| {
            UsageError(format!("invalid value '{actors}' for --actors: a whole number >= 1 is required"))
        })?;
        let first_index = first
            .map(|f| {
                f.parse::<u32>()
                    .map_err(|_| UsageError(format!("invalid value '{f}' for --first-index: a whole number")))
            })
            .transpose()?;
        let out = out.map_or_else(default_out, PathBuf::from);
        Ok(Self { connect, actors, first_index, run_id, out, link_timeout, actor_args })
    }
}

/// What the bridge says once it joined the run.
fn ready(path: &Path) -> Option<(String, u32)> {
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()?;
    Some((v["run_id"].as_str()?.to_string(), u32::try_from(v["first_index"].as_u64()?).ok()?))
}

/// Runs the actor host to its end; returns the exit status.
pub fn actors(env: &Env, host: &Host) -> std::io::Result<i32> {
    std::fs::create_dir_all(&host.out)?;
    let ready_path = host.out.join("ready.json");
    let _ = std::fs::remove_file(&ready_path);
    let mut cmd = env.command("bridge");
    cmd.args(["--connect", &host.connect, "--actors", &host.actors.to_string()]);
    cmd.arg("--ready").arg(&ready_path).arg("--report").arg(host.out.join("bridge.json"));
    for (flag, v) in [("--first-index", host.first_index.map(|f| f.to_string())), ("--run-id", host.run_id.clone())] {
        if let Some(v) = v {
            cmd.args([flag, &v]);
        }
    }
    if let Some(t) = &host.link_timeout {
        cmd.args(["--link-timeout", t]);
    }
    let mut bridge = cmd.spawn()?;
    let (run_id, first) = loop {
        if let Some(r) = ready(&ready_path) {
            break r;
        }
        if let Some(status) = bridge.try_wait()? {
            let s = shell_status(status);
            env.say(format!("the bridge exited (status {s}) before joining the run; see its message above"));
            return Ok(if s == 0 { 1 } else { s });
        }
        if env.term.load(Ordering::Relaxed) {
            return Ok(stop(env, &mut bridge, &mut []));
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let mut actors = Vec::new();
    for i in first..first + host.actors {
        let log = std::fs::File::create(host.out.join(format!("actor-{i}.json")))?;
        let args = ["--run-id".to_string(), run_id.clone(), "--index".into(), i.to_string()];
        actors.push((i, env.command("actor").args(args).args(&host.actor_args).stdout(log).spawn()?));
    }
    let status = loop {
        if let Some(status) = bridge.try_wait()? {
            break shell_status(status);
        }
        if env.term.load(Ordering::Relaxed) {
            return Ok(stop(env, &mut bridge, &mut actors));
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    if status != 0 {
        env.say(format!("the bridge failed (exit {status})"));
    }
    Ok(end_actors(env, &mut actors, status))
}

/// After the bridge ended: gives the actors 5 s, stops the rest; a failed actor's
/// status is the host's if the bridge's was 0.
fn end_actors(env: &Env, actors: &mut [(u32, Child)], mut status: i32) -> i32 {
    let start = Instant::now();
    while actors.iter_mut().any(|(_, c)| matches!(c.try_wait(), Ok(None))) && start.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(100));
    }
    for (i, c) in actors.iter_mut() {
        let _ = shared::sys::send_signal(c.id(), libc::SIGTERM);
        let s = c.wait().map(shell_status).unwrap_or(0);
        // 143: stopped by the SIGTERM just sent.
        if s != 0 && s != 143 {
            env.say(format!("actor {i} exited with status {s}"));
            if status == 0 {
                status = s;
            }
        }
    }
    status
}

/// Ctrl-C: stops the bridge and the actors, exits 130.
fn stop(env: &Env, bridge: &mut Child, actors: &mut [(u32, Child)]) -> i32 {
    env.say("stopping");
    for c in std::iter::once(&mut *bridge).chain(actors.iter_mut().map(|(_, c)| c)) {
        let _ = shared::sys::send_signal(c.id(), libc::SIGTERM);
    }
    let _ = bridge.wait();
    for (_, c) in actors.iter_mut() {
        let _ = c.wait();
    }
    130
}

#[cfg(test)]
mod tests {
    use super::*;

    fn host(args: &[&str]) -> Result<Host, UsageError> {
        Host::from_args(&args.iter().map(|s| s.to_string()).collect::<Vec<_>>(), || "here".into())
    }

    #[test]
    fn an_actor_host_needs_a_bridge_and_a_count() {
        let h = host(&["--connect", "tcp/h:1", "--actors", "2", "--wait-for-learner", "9"]).unwrap();
        assert_eq!(
            (h.actors, h.out.clone(), h.actor_args.clone()),
            (2, "here".into(), vec!["--wait-for-learner".into(), "9".into()])
        );
        assert!(host(&["--actors", "2"]).unwrap_err().0.contains("--connect"));
        assert!(host(&["--connect", "x"]).unwrap_err().0.contains("--actors"));
        assert!(host(&["--connect", "x", "--actors", "1", "--first-index", "z"])
            .unwrap_err()
            .0
            .contains("--first-index"));
    }

    #[test]
    fn ready_json_names_the_run_and_the_first_index() {
        let dir = std::env::temp_dir().join(format!("zc-dqn-ready-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("ready.json");
        assert_eq!(ready(&p), None);
        std::fs::write(&p, r#"{"run_id": "r-1", "first_index": 3, "actors": 2}"#).unwrap();
        assert_eq!(ready(&p), Some(("r-1".into(), 3)));
        std::fs::write(&p, r#"{"run_id": "r-1""#).unwrap();
        assert_eq!(ready(&p), None, "half written");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
