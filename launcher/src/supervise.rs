//! `launch train`: starts the learner, the local actors and (for remote actors) the
//! bridge, keeps them running by the [`rules`](crate::rules), stops everything on
//! Ctrl-C or when training ends, and cleans the run's shared memory.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::plan::Plan;
use crate::rules::{in_s, shell_status, Restarts, Verdict};

/// How often the supervisor looks at its children.
const POLL: Duration = Duration::from_millis(200);

/// How long children get to exit on their own after the learner ended.
const GRACE: Duration = Duration::from_secs(5);

/// Where the binaries are and what the messages are prefixed with.
#[derive(Debug, Clone)]
pub struct Env {
    /// The directory of `learner`, `actor` and `bridge`.
    pub bin: PathBuf,
    /// The name messages start with (`train.sh` when the script runs it).
    pub name: String,
    /// Set by SIGINT or SIGTERM.
    pub term: Arc<AtomicBool>,
}

impl Env {
    /// Says `msg` on stderr, prefixed with the launcher's name.
    pub fn say(&self, msg: impl std::fmt::Display) {
        eprintln!("{}: {msg}", self.name);
    }

    /// A command running binary `name` of [`Self::bin`].
    pub fn command(&self, name: &str) -> Command {
        Command::new(self.bin.join(name))
    }

    /// The same, on CPU `cpu` (through `taskset`) when given one.
    fn command_on(&self, name: &str, cpu: Option<u32>) -> Command {
        path_on(&self.bin.join(name), cpu)
    }

    /// Removes what processes that died without cleaning up (SIGKILL, OOM) left in
    /// /dev/shm and /tmp/iceoryx2 (live runs are not touched).
    pub fn cleanup_shm(&self) {
        let _ = self.command("actor").arg("--cleanup").stdout(Stdio::null()).stderr(Stdio::null()).status();
    }
}

/// A command running the binary at `path`, on CPU `cpu` (through `taskset`) when given one.
fn path_on(path: &Path, cpu: Option<u32>) -> Command {
    match cpu {
        Some(cpu) => {
            let mut c = Command::new("taskset");
            c.arg("-c").arg(cpu.to_string()).arg(path);
            c
        }
        None => Command::new(path),
    }
}

/// The program the actors and the evaluator run, and its first arguments: `--gym`'s
/// Python script, `--actor-bin`, else the stock `actor` beside the launcher.
fn actor_program(env: &Env, plan: &Plan) -> (PathBuf, Vec<String>) {
    if let Some((program, args)) = plan.actor_command.as_ref().and_then(|c| c.split_first()) {
        return (PathBuf::from(program), args.to_vec());
    }
    (plan.actor_bin.clone().unwrap_or_else(|| env.bin.join("actor")), Vec::new())
}

/// The CPUs this process may run on, from `/proc/self/status` (`Cpus_allowed_list`).
fn allowed_cpus() -> Vec<u32> {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let list = status.lines().find_map(|l| l.strip_prefix("Cpus_allowed_list:")).unwrap_or("").trim();
    list.split(',')
        .filter_map(|r| match r.split_once('-') {
            Some((a, b)) => Some(a.parse().ok()?..=b.parse().ok()?),
            None => r.parse().ok().map(|c| c..=c),
        })
        .flatten()
        .collect()
}

/// The CPU of slot `k` (0: the learner, `i + 1`: actor `i`) under `--pin`.
fn cpu_of(plan: &Plan, cpus: &[u32], k: u32) -> Option<u32> {
    (plan.pin && !cpus.is_empty()).then(|| cpus[k as usize % cpus.len()])
}

/// A supervised child process.
#[derive(Debug)]
struct Proc {
    child: Option<Child>,
    started: Instant,
    restarts: Restarts,
    /// When it is to be started again.
    due: Option<Instant>,
}

impl Proc {
    fn new(child: Child) -> Self {
        Self { child: Some(child), started: Instant::now(), restarts: Restarts::default(), due: None }
    }

    /// Its exit status if it exited since the last look.
    fn exited(&mut self) -> Option<ExitStatus> {
        let status = self.child.as_mut()?.try_wait().ok()??;
        self.child = None;
        Some(status)
    }

    /// Whether a restart is due now.
    fn restart_due(&mut self) -> bool {
        let due = self.child.is_none() && self.due.is_some_and(|t| Instant::now() >= t);
        if due {
            self.due = None;
        }
        due
    }

    fn started(&mut self, child: Child) {
        self.child = Some(child);
        self.started = Instant::now();
    }

    fn terminate(&self) {
        if let Some(c) = &self.child {
            signal(c, libc::SIGTERM);
        }
    }

    /// Waits for it to exit; its status, if it was running.
    fn wait(&mut self) -> Option<i32> {
        let status = self.child.take()?.wait().ok()?;
        Some(shell_status(status))
    }
}

/// What to do about process `p` (named `who`), which exited with `status`: schedule
/// its restart after its backoff (saying so), or `Some` reason to stop the run.
fn after_exit(env: &Env, p: &mut Proc, who: &str, status: ExitStatus, max: u32) -> Option<(String, i32)> {
    let s = shell_status(status);
    match p.restarts.process(who, s, p.started.elapsed(), max) {
        Verdict::Done => None,
        Verdict::Fatal { reason, status } => Some((reason, status)),
        Verdict::Restart { after, n } => {
            env.say(format!(
                "{who} exited with status {s}; restarting it in {} (restart {n} in a row of at most {max})",
                in_s(after)
            ));
            p.due = Some(Instant::now() + after);
            None
        }
    }
}

/// Asks `child` to stop (an exited one that was not waited for yet is a harmless error).
fn signal(child: &Child, sig: i32) {
    let _ = shared::sys::send_signal(child.id(), sig);
}

/// The running run: its plan, its children and what happened to them.
struct Run<'a> {
    env: &'a Env,
    plan: &'a Plan,
    cpus: Vec<u32>,
    learner: Proc,
    bridge: Option<Proc>,
    actors: Vec<Proc>,
    /// The evaluator process (`--evaluator process`).
    evaluator: Option<Proc>,
    actor_restarts: u64,
    evaluator_restarts: u64,
    learner_resumes: u64,
}

/// Runs `plan` to its end; returns the launcher's exit status.
pub fn train(env: &Env, plan: &Plan) -> std::io::Result<i32> {
    std::fs::create_dir_all(&plan.out)?;
    let cpus = allowed_cpus();
    let learner = env.command_on("learner", cpu_of(plan, &cpus, 0)).arg("train").args(&plan.learner_args).spawn()?;
    let learner = Proc::new(learner);
    let mut run = Run {
        env,
        plan,
        cpus,
        learner,
        bridge: None,
        actors: Vec::new(),
        evaluator: None,
        actor_restarts: 0,
        evaluator_restarts: 0,
        learner_resumes: 0,
    };
    if let Some((remote, listen)) = &plan.remote {
        let report = plan.out.join("bridge.json");
        let args = ["--listen", listen, "--run-id", &plan.run_id, "--first-index", &plan.actors.to_string()];
        let child = env.command("bridge").args(args).arg("--report").arg(report).spawn()?;
        run.bridge = Some(Proc::new(child));
        let port = listen.rsplit(':').next().unwrap_or("PORT");
        env.say(format!(
            "waiting for {remote} remote actor(s); on each actor host run: \
             scripts/remote_actors.sh --connect tcp/THIS_HOST:{port} --actors N"
        ));
    }
    let fresh = plan.learner_args.iter().all(|a| a != "--resume");
    for i in 0..plan.actors {
        let log = actor_log(&plan.out, i, fresh)?;
        run.actors.push(Proc::new(spawn_actor(env, plan, &run.cpus, i, log)?));
    }
    if plan.evaluator {
        run.evaluator = Some(Proc::new(spawn_evaluator(env, plan, fresh)?));
    }
    let status = run.supervise()?;
    Ok(run.wind_down(status))
}

/// `DIR/actor-<i>.json`: one JSON line per actor process of index `i` (emptied at the
/// start of a fresh run, appended to on a resume).
fn actor_log(out: &Path, i: u32, fresh: bool) -> std::io::Result<std::fs::File> {
    let path = out.join(format!("actor-{i}.json"));
    std::fs::OpenOptions::new().create(true).append(!fresh).write(true).truncate(fresh).open(path)
}

/// The evaluator process, its reports appended to `DIR/evaluator.json` (emptied on a fresh run).
fn spawn_evaluator(env: &Env, plan: &Plan, fresh: bool) -> std::io::Result<Child> {
    let path = plan.out.join("evaluator.json");
    let log = std::fs::OpenOptions::new().create(true).append(!fresh).write(true).truncate(fresh).open(path)?;
    let (program, first) = actor_program(env, plan);
    Command::new(program).args(first).args(plan.evaluator_args()).stdout(log).spawn()
}

fn spawn_actor(env: &Env, plan: &Plan, cpus: &[u32], i: u32, log: std::fs::File) -> std::io::Result<Child> {
    let (program, first) = actor_program(env, plan);
    path_on(&program, cpu_of(plan, cpus, i + 1)).args(first).args(plan.actor_args(i)).stdout(log).spawn()
}

impl Run<'_> {
    /// Looks after the children until the learner ends or the run is stopped;
    /// returns the status so far (0, or why the run was stopped).
    fn supervise(&mut self) -> std::io::Result<Option<i32>> {
        loop {
            if self.env.term.load(Ordering::Relaxed) {
                self.interrupted();
            }
            if let Some(done) = self.look_after_learner()? {
                return Ok(Some(done));
            }
            let trouble = match self.look_after_bridge() {
                Some(t) => Some(t),
                None => self.look_after_actors()?.or(self.look_after_evaluator()?),
            };
            if let Some((reason, status)) = trouble {
                self.env.say(format!("{reason}; stopping the run"));
                self.learner.terminate();
                if let Some(learner) = self.learner.wait().filter(|s| *s != 0) {
                    self.env.say(format!("learner failed (exit {learner})"));
                }
                return Ok(Some(status));
            }
            std::thread::sleep(POLL);
        }
    }

    /// The learner: resumed after a kill when actors wait for it; `Some(status)` once it ended.
    fn look_after_learner(&mut self) -> std::io::Result<Option<i32>> {
        if let Some(status) = self.learner.exited() {
            let s = shell_status(status);
            let ran = self.learner.started.elapsed();
            let resumable = self.plan.wait_for_learner.is_some() && self.plan.out.join("checkpoint.bin").is_file();
            match self.learner.restarts.learner(s, ran, self.plan.max_restarts, resumable) {
                Verdict::Restart { after, n } => {
                    let (out, max) = (self.plan.out.display(), self.plan.max_restarts);
                    self.env.say(format!(
                        "the learner died (exit {s}); resuming it from {out}/checkpoint.bin in {} \
                         (restart {n} in a row of at most {max}); the actors wait for it",
                        in_s(after)
                    ));
                    self.learner.due = Some(Instant::now() + after);
                }
                Verdict::Done => return Ok(Some(0)),
                Verdict::Fatal { status, .. } => {
                    self.env.say(format!("learner failed (exit {status})"));
                    return Ok(Some(status));
                }
            }
        } else if self.learner.restart_due() {
            self.learner_resumes += 1;
            let mut cmd = self.env.command_on("learner", cpu_of(self.plan, &self.cpus, 0));
            cmd.arg("train").arg("--resume").arg(&self.plan.out);
            if self.plan.quiet {
                cmd.arg("--quiet");
            }
            self.learner.started(cmd.spawn()?);
        }
        Ok(None)
    }

    /// The bridge: a failure stops the run.
    fn look_after_bridge(&mut self) -> Option<(String, i32)> {
        let s = shell_status(self.bridge.as_mut()?.exited()?);
        (s != 0).then(|| (format!("the bridge for remote actors failed (exit {s}); see its message above"), s))
    }

    /// The actors: restarted with backoff; `Some` when one cannot be kept running.
    fn look_after_actors(&mut self) -> std::io::Result<Option<(String, i32)>> {
        for i in 0..self.actors.len() {
            let index = i as u32;
            let a = &mut self.actors[i];
            if let Some(status) = a.exited() {
                if let Some(stop) = after_exit(self.env, a, &format!("actor {i}"), status, self.plan.max_restarts) {
                    return Ok(Some(stop));
                }
            } else if a.restart_due() {
                self.actor_restarts += 1;
                let log = actor_log(&self.plan.out, index, false)?;
                let child = spawn_actor(self.env, self.plan, &self.cpus, index, log)?;
                self.actors[i].started(child);
            }
        }
        Ok(None)
    }

    /// The evaluator: restarted with backoff as an actor is; `Some` when it cannot be kept running.
    fn look_after_evaluator(&mut self) -> std::io::Result<Option<(String, i32)>> {
        let Some(e) = self.evaluator.as_mut() else { return Ok(None) };
        if let Some(status) = e.exited() {
            return Ok(after_exit(self.env, e, "the evaluator", status, self.plan.max_restarts));
        } else if e.restart_due() {
            self.evaluator_restarts += 1;
            e.started(spawn_evaluator(self.env, self.plan, false)?);
        }
        Ok(None)
    }

    fn all(&self) -> impl Iterator<Item = &Proc> {
        std::iter::once(&self.learner).chain(&self.bridge).chain(&self.actors).chain(&self.evaluator)
    }

    fn all_mut(&mut self) -> impl Iterator<Item = &mut Proc> {
        std::iter::once(&mut self.learner).chain(&mut self.bridge).chain(&mut self.actors).chain(&mut self.evaluator)
    }

    fn alive(&mut self) -> usize {
        self.all_mut()
            .filter_map(|p| p.child.as_mut())
            .map(|c| matches!(c.try_wait(), Ok(None)))
            .filter(|&alive| alive)
            .count()
    }

    /// Sends every running child SIGTERM and waits for each.
    fn stop_all(&mut self) {
        self.all().for_each(Proc::terminate);
        self.all_mut().for_each(|p| {
            p.wait();
        });
    }

    /// Ctrl-C or SIGTERM: stops every child, cleans the shared memory, exits 130.
    fn interrupted(&mut self) -> ! {
        let n = self.alive();
        self.env.say(format!("stopping {n} process(es)"));
        self.stop_all();
        self.env.cleanup_shm();
        std::process::exit(130);
    }

    /// After the learner ended (it told its actors to stop and waited for their final
    /// batches): gives stragglers a moment, stops them, cleans up; returns the status.
    fn wind_down(&mut self, status: Option<i32>) -> i32 {
        let start = Instant::now();
        while self.alive() > 0 && start.elapsed() < GRACE {
            std::thread::sleep(Duration::from_millis(100));
        }
        self.stop_all();
        if self.actor_restarts > 0 {
            self.env.say(format!("restarted actors {} time(s)", self.actor_restarts));
        }
        if self.evaluator_restarts > 0 {
            self.env.say(format!("restarted the evaluator {} time(s)", self.evaluator_restarts));
        }
        if self.learner_resumes > 0 {
            self.env.say(format!("resumed the learner {} time(s)", self.learner_resumes));
        }
        self.env.cleanup_shm();
        status.unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pinning_spreads_slots_over_the_allowed_cpus() {
        let cpus = allowed_cpus();
        assert!(!cpus.is_empty(), "Cpus_allowed_list unreadable");
        let plan = Plan::from_args(&["--pin".to_string()], || "r".into()).unwrap();
        let slots: Vec<Option<u32>> = (0..4).map(|k| cpu_of(&plan, &[2, 5], k)).collect();
        assert_eq!(slots, [Some(2), Some(5), Some(2), Some(5)]);
        let unpinned = Plan::from_args(&[], || "r".into()).unwrap();
        assert_eq!(cpu_of(&unpinned, &cpus, 1), None);
    }
}
