//! The actor process's loop against a learner over shared memory.
//!
//! Open the run's services (waiting up to `--connect-timeout` for the learner), take
//! the config and the current weights from the learner, then: check for newer
//! weights (non-blocking) → step → write the transition into the batch being filled
//! in shared memory → send it when full or at an episode's end. When the learner's
//! credit is used up the actor blocks on the control event (no CPU) until credit
//! returns. It stops when the learner says so, on SIGINT/SIGTERM, or when the
//! learner's heartbeat stops.

use std::time::{Duration, Instant};

use rand::rngs::StdRng;
use rand::SeedableRng;
use shared::mlp::{Layout, Mlp};
use shared::transport::{ActorPorts, Names, TransportError};
use shared::wire::{WireConfig, BATCH_FINAL, MAX_SEND_BATCH};

use crate::Actor;

/// Why an actor refused to run or stopped abnormally.
#[derive(Debug, thiserror::Error)]
pub enum ActorError {
    /// Shared-memory transport failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The learner's config disagrees with what this actor was told on its command line.
    #[error("{what} mismatch: this actor was started with {ours}, the learner runs {theirs}")]
    Mismatch {
        /// What differs (`frames`, `layout`).
        what: &'static str,
        /// This actor's value.
        ours: String,
        /// The learner's value.
        theirs: String,
    },
    /// The learner's config or weights are malformed.
    #[error("malformed message from the learner: {0}")]
    Malformed(String),
    /// No heartbeat from the learner.
    #[error("the learner stopped answering (no heartbeat for {0:.1?}); exiting")]
    LearnerGone(Duration),
    /// The environment refused a step (a bug if it happens).
    #[error("environment: {0}")]
    Env(#[from] shared::cartpole::StepError),
}

/// What the actor may be told on its command line, checked against the learner.
#[derive(Debug, Clone, Default)]
pub struct Expect {
    /// Frames this actor expects.
    pub frames: Option<usize>,
    /// Layout this actor expects.
    pub layout: Option<Layout>,
}

/// Options of the actor loop.
#[derive(Debug, Clone)]
pub struct RemoteOptions {
    /// Wait this long for the learner to appear.
    pub connect_timeout: Duration,
    /// Declare the learner gone after this long without a heartbeat.
    pub learner_timeout: Duration,
}

/// What one actor did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ActorReport {
    /// Actor index.
    pub index: u32,
    /// Env steps taken.
    pub env_steps: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Transitions sent.
    pub transitions_sent: u64,
    /// Batches the transport reported as not delivered.
    pub batches_undelivered: u64,
    /// Weight versions loaded.
    pub weight_updates: u64,
    /// Last policy version.
    pub policy_version: u64,
    /// Seconds spent blocked waiting for credit.
    pub blocked_s: f64,
}

fn check(cfg: &WireConfig, expect: &Expect) -> Result<Layout, ActorError> {
    let layout = cfg.layout().ok_or_else(|| ActorError::Malformed(format!("layout sizes {:?}", cfg.sizes)))?;
    if layout.fingerprint() != cfg.fingerprint {
        return Err(ActorError::Malformed("layout fingerprint does not match its sizes".into()));
    }
    if cfg.send_batch == 0 || cfg.send_batch as usize > MAX_SEND_BATCH {
        return Err(ActorError::Malformed(format!("send batch {}", cfg.send_batch)));
    }
    if let Some(f) = expect.frames {
        if f != cfg.frames as usize {
            return Err(ActorError::Mismatch { what: "frames", ours: f.to_string(), theirs: cfg.frames.to_string() });
        }
    }
    if let Some(l) = &expect.layout {
        if *l != layout {
            return Err(ActorError::Mismatch { what: "layout", ours: l.to_string(), theirs: layout.to_string() });
        }
    }
    Ok(layout)
}

/// Runs actor `index` of run `run_id` until the learner stops it.
pub fn run_remote(run_id: &str, index: u32, expect: &Expect, opts: &RemoteOptions) -> Result<ActorReport, ActorError> {
    let names = Names::new(run_id)?;
    let (mut ports, cfg) = ActorPorts::open(&names, index, opts.connect_timeout)?;
    let layout = check(&cfg, expect)?;
    let schedule =
        cfg.schedule_for(index).ok_or_else(|| ActorError::Malformed(format!("schedule kind {}", cfg.schedule_kind)))?;
    let frames = cfg.frames as usize;
    let fingerprint = layout.fingerprint();
    let num_params = layout.num_params();
    let mut actor =
        Actor::new(index, cfg.seed, frames, Mlp::new(layout.clone(), &mut StdRng::seed_from_u64(0)), schedule);
    let mut report = ActorReport { index, ..Default::default() };

    // Weights: the learner keeps the newest as history, so they are there at once.
    let start = Instant::now();
    let mut version: Option<u64> = None;
    let mut bad_weights: Option<ActorError> = None;
    let mut load = |ports: &mut ActorPorts, actor: &mut Actor, version: &mut Option<u64>| -> Result<(), ActorError> {
        let got = ports.poll_weights(*version, |h, w| {
            if h.fingerprint != fingerprint || w.len() != num_params {
                bad_weights = Some(ActorError::Mismatch {
                    what: "layout",
                    ours: format!("{layout} (fingerprint {fingerprint:016x}, {num_params} floats)"),
                    theirs: format!("weights with fingerprint {:016x}, {} floats", h.fingerprint, w.len()),
                });
            } else if actor.load_policy(h.version, w).is_err() {
                bad_weights = Some(ActorError::Malformed("weights length".into()));
            }
        })?;
        if let Some(e) = bad_weights.take() {
            return Err(e);
        }
        if got.is_some() {
            *version = got;
        }
        Ok(())
    };
    while version.is_none() {
        load(&mut ports, &mut actor, &mut version)?;
        if version.is_none() {
            if start.elapsed() > opts.connect_timeout {
                return Err(TransportError::NoLearner {
                    run_id: run_id.into(),
                    waited: start.elapsed(),
                    last: "config arrived but no weights".into(),
                }
                .into());
            }
            ports.wait_for_control(Duration::from_millis(10))?;
        }
    }

    let send_batch = cfg.send_batch as usize;
    let window = cfg.window;
    let (mut seq, mut sent_total, mut in_batch) = (0u64, 0u64, 0usize);
    let mut heartbeat = (0u64, Instant::now());
    let mut loaded = 0u64;
    loop {
        // Control: stop, heartbeat, credit.
        let control = ports.control()?;
        if let Some(c) = control {
            if c.stop != 0 {
                break;
            }
            if c.heartbeat != heartbeat.0 {
                heartbeat = (c.heartbeat, Instant::now());
            }
        }
        if heartbeat.1.elapsed() > opts.learner_timeout {
            return Err(ActorError::LearnerGone(heartbeat.1.elapsed()));
        }
        if ports.termination_requested() {
            break;
        }
        let acked = control.map_or(0, |c| c.acked.get(index as usize).copied().unwrap_or(0));
        if sent_total + in_batch as u64 >= acked + window {
            // Out of credit: send what we hold, then sleep until the learner hands some back.
            if in_batch > 0 {
                sent_total += in_batch as u64;
                report.batches_undelivered += u64::from(!ports.send(index, seq, sent_total, 0)?);
                seq += 1;
                in_batch = 0;
            }
            let t0 = Instant::now();
            ports.wait_for_control(Duration::from_millis(100))?;
            report.blocked_s += t0.elapsed().as_secs_f64();
            continue;
        }
        load(&mut ports, &mut actor, &mut version)?;
        if actor.policy_version() != report.policy_version {
            loaded += 1;
            report.policy_version = actor.policy_version();
        }
        let (t, end) = actor.step()?;
        in_batch = ports.push(&t)?;
        report.episodes += u64::from(end.is_some());
        if in_batch >= send_batch || end.is_some() {
            sent_total += in_batch as u64;
            report.batches_undelivered += u64::from(!ports.send(index, seq, sent_total, 0)?);
            seq += 1;
            in_batch = 0;
        }
    }
    // The final batch carries what is left and the total, so the learner's accounting is exact.
    sent_total += in_batch as u64;
    report.batches_undelivered += u64::from(!ports.send(index, seq, sent_total, BATCH_FINAL)?);
    report.env_steps = actor.steps();
    report.transitions_sent = sent_total;
    report.weight_updates = loaded;
    Ok(report)
}
