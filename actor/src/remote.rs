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
use shared::transition::Transition;
use shared::transport::{ActorLink, ActorPorts, Names, TransportError, WeightPorts};
use shared::wire::{WireConfig, BATCH_FINAL, MAX_SEND_BATCH};

use crate::{Actor, TransitionSink, WeightSource};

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
    /// Policy version of the weights loaded at start (the learner's newest then).
    pub first_policy_version: u64,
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

/// The shared-memory [`TransitionSink`]: writes transitions straight into the loaned
/// batch sample and sends it when full or at an episode's end.
struct ShmSink<'a> {
    link: &'a mut ActorLink,
    index: u32,
    send_batch: usize,
    seq: u64,
    sent_total: u64,
    in_batch: usize,
    undelivered: u64,
}

impl ShmSink<'_> {
    fn send(&mut self, flags: u32) -> Result<(), TransportError> {
        self.sent_total += self.in_batch as u64;
        self.undelivered += u64::from(!self.link.send(self.index, self.seq, self.sent_total, flags)?);
        self.seq += 1;
        self.in_batch = 0;
        Ok(())
    }

    /// Transitions sent or being written.
    fn outstanding(&self) -> u64 {
        self.sent_total + self.in_batch as u64
    }
}

impl TransitionSink for ShmSink<'_> {
    type Error = TransportError;
    fn push(&mut self, t: &Transition, episode_end: bool) -> Result<(), TransportError> {
        self.in_batch = self.link.push(t)?;
        if self.in_batch >= self.send_batch || episode_end {
            self.send(0)?;
        }
        Ok(())
    }
}

/// The shared-memory [`WeightSource`]: the newest weights sample, checked against
/// this actor's layout and loaded with one copy.
struct ShmWeights<'a> {
    ports: &'a mut WeightPorts,
    layout: Layout,
}

impl ShmWeights<'_> {
    /// Loads weights newer than `current` (`None`: any); returns the version loaded.
    fn load(&mut self, actor: &mut Actor, current: Option<u64>) -> Result<Option<u64>, ActorError> {
        let (fingerprint, n, layout) = (self.layout.fingerprint(), self.layout.num_params(), &self.layout);
        self.ports.poll_weights(current, |h, w| {
            if h.fingerprint != fingerprint || w.len() != n {
                return Err(ActorError::Mismatch {
                    what: "layout",
                    ours: format!("{layout} (fingerprint {fingerprint:016x}, {n} floats)"),
                    theirs: format!("weights with fingerprint {:016x}, {} floats", h.fingerprint, w.len()),
                });
            }
            actor.load_policy(h.version, w).map_err(|e| ActorError::Malformed(e.to_string()))
        })
    }
}

impl WeightSource for ShmWeights<'_> {
    type Error = ActorError;
    fn refresh(&mut self, actor: &mut Actor) -> Result<bool, ActorError> {
        let current = actor.policy_version();
        Ok(self.load(actor, Some(current))?.is_some())
    }
}

/// Runs actor `index` of run `run_id` until the learner stops it.
pub fn run_remote(run_id: &str, index: u32, expect: &Expect, opts: &RemoteOptions) -> Result<ActorReport, ActorError> {
    let names = Names::new(run_id)?;
    let (ports, cfg) = ActorPorts::open(&names, index, opts.connect_timeout)?;
    let ActorPorts { mut link, weights: mut weight_ports } = ports;
    let layout = check(&cfg, expect)?;
    let schedule =
        cfg.schedule_for(index).ok_or_else(|| ActorError::Malformed(format!("schedule kind {}", cfg.schedule_kind)))?;
    let frames = cfg.frames as usize;
    let mut actor =
        Actor::new(index, cfg.seed, frames, Mlp::new(layout.clone(), &mut StdRng::seed_from_u64(0)), schedule);
    let mut report = ActorReport { index, ..Default::default() };
    let mut weights = ShmWeights { ports: &mut weight_ports, layout };

    // Weights: the learner keeps the newest as history, so they are there at once.
    let start = Instant::now();
    while weights.load(&mut actor, None)?.is_none() {
        if start.elapsed() > opts.connect_timeout {
            let last = "config arrived but no weights".into();
            return Err(TransportError::NoLearner { run_id: run_id.into(), waited: start.elapsed(), last }.into());
        }
        link.wait_for_control(Duration::from_millis(10))?;
    }
    report.first_policy_version = actor.policy_version();

    let window = cfg.window;
    let mut sink = ShmSink {
        link: &mut link,
        index,
        send_batch: cfg.send_batch as usize,
        seq: 0,
        sent_total: 0,
        in_batch: 0,
        undelivered: 0,
    };
    let mut heartbeat = (0u64, Instant::now());
    loop {
        // Control: stop, heartbeat, credit.
        let control = sink.link.control()?;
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
        if sink.link.termination_requested() {
            break;
        }
        let acked = control.map_or(0, |c| c.acked.get(index as usize).copied().unwrap_or(0));
        if sink.outstanding() >= acked + window {
            // Out of credit: send what we hold, then sleep until the learner hands some back.
            if sink.in_batch > 0 {
                sink.send(0)?;
            }
            let t0 = Instant::now();
            sink.link.wait_for_control(Duration::from_millis(100))?;
            report.blocked_s += t0.elapsed().as_secs_f64();
            continue;
        }
        let version = actor.policy_version();
        let end = actor.act::<_, _, ActorError>(&mut sink, &mut weights)?;
        report.weight_updates += u64::from(actor.policy_version() != version);
        report.episodes += u64::from(end.is_some());
    }
    // The final batch carries what is left and the total, so the learner's accounting is exact.
    sink.send(BATCH_FINAL)?;
    report.env_steps = actor.steps();
    report.transitions_sent = sink.sent_total;
    report.batches_undelivered = sink.undelivered;
    report.policy_version = actor.policy_version();
    Ok(report)
}
