//! The run's status service (`status`): what the learner publishes a few times a
//! second for `learner top`, a latest-value service like control (history 1, so a
//! viewer that attaches gets the newest at once). Viewers only read: they attach and
//! detach at any time, and the learner never waits for one.

use std::time::{Duration, Instant};

use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::error::{ipc, TransportError};
use crate::names::Names;
use crate::node::{latest_qos, node, Svc};
use crate::wire::{MAX_ACTORS, PROTOCOL_VERSION};

/// Service leaf name.
pub const STATUS: &str = "status";
/// Viewers that may be attached at once.
pub const MAX_VIEWERS: usize = 8;
/// Episode returns a status carries (the newest last).
pub const STATUS_RETURNS: usize = 120;
/// Greedy evaluations a status carries (the newest last).
pub const STATUS_EVALS: usize = 12;

/// Where an actor slot's current process stands.
pub mod state {
    /// No process sent on the slot.
    pub const NONE: u32 = 0;
    /// Its current process sends.
    pub const ALIVE: u32 = 1;
    /// Its current process sent its final batch.
    pub const FINISHED: u32 = 2;
    /// Its current process died (the learner removed its resources); no successor yet.
    pub const DEAD: u32 = 3;
}

/// One actor slot in a [`RunStatus`].
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("zcdqn::ActorStatus")]
pub struct ActorStatus {
    /// Env steps taken in from the slot over the run.
    pub env_steps: u64,
    /// Policy version of its newest transition.
    pub policy_version: u64,
    /// Its env steps a second since the previous status.
    pub steps_per_s: f32,
    /// ε of its newest transition.
    pub epsilon: f32,
    /// Processes that took the slot over from an earlier one.
    pub restarts: u32,
    /// A [`state`] value.
    pub state: u32,
}

/// What `learner top` shows.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("zcdqn::RunStatus")]
pub struct RunStatus {
    /// [`PROTOCOL_VERSION`] of the learner.
    pub protocol: u32,
    /// 1 once the run is over (the last status of the learner process).
    pub finished: u32,
    /// Seconds of the run.
    pub wall_s: f64,
    /// Env steps taken in.
    pub env_steps: u64,
    /// Learner updates.
    pub updates: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Env steps a second since the previous status.
    pub env_steps_per_s: f64,
    /// Updates a second since the previous status.
    pub updates_per_s: f64,
    /// Transitions in the replay buffer.
    pub replay_len: u64,
    /// Its capacity.
    pub replay_capacity: u64,
    /// The replay ratio asked for (`--updates-per-step`).
    pub updates_per_step: f64,
    /// The ratio kept: updates per env step taken in since training started.
    pub ratio_kept: f64,
    /// Mean return of the last 20 episodes.
    pub mean_return_20: f64,
    /// Mean policy lag (updates behind) of the transitions taken in.
    pub policy_lag: f64,
    /// Evaluations in `eval_*` (the newest last).
    pub evals: u32,
    /// Returns in `returns` (the newest last).
    pub returns: u32,
    /// Env steps of each evaluation.
    pub eval_steps: [u64; STATUS_EVALS],
    /// Mean return of each evaluation.
    pub eval_means: [f32; STATUS_EVALS],
    /// The newest episode returns.
    pub recent_returns: [f32; STATUS_RETURNS],
    /// Actor slots in `actor` (the highest slot sent on, plus one).
    pub actors: u32,
    /// Padding.
    pub _pad: u32,
    /// Per actor slot.
    pub actor: [ActorStatus; MAX_ACTORS],
}

impl Default for RunStatus {
    fn default() -> Self {
        Self {
            protocol: PROTOCOL_VERSION,
            finished: 0,
            wall_s: 0.0,
            env_steps: 0,
            updates: 0,
            episodes: 0,
            env_steps_per_s: 0.0,
            updates_per_s: 0.0,
            replay_len: 0,
            replay_capacity: 0,
            updates_per_step: 0.0,
            ratio_kept: 0.0,
            mean_return_20: 0.0,
            policy_lag: 0.0,
            evals: 0,
            returns: 0,
            eval_steps: [0; STATUS_EVALS],
            eval_means: [0.0; STATUS_EVALS],
            recent_returns: [0.0; STATUS_RETURNS],
            actors: 0,
            _pad: 0,
            actor: [ActorStatus::default(); MAX_ACTORS],
        }
    }
}

impl RunStatus {
    /// The evaluations carried: (env steps, mean return), oldest first.
    pub fn eval_points(&self) -> impl Iterator<Item = (u64, f32)> + '_ {
        let n = (self.evals as usize).min(STATUS_EVALS);
        self.eval_steps[..n].iter().copied().zip(self.eval_means[..n].iter().copied())
    }

    /// The returns carried, oldest first.
    pub fn returns(&self) -> &[f32] {
        &self.recent_returns[..(self.returns as usize).min(STATUS_RETURNS)]
    }

    /// The actor slots carried.
    pub fn actors(&self) -> &[ActorStatus] {
        &self.actor[..(self.actors as usize).min(MAX_ACTORS)]
    }
}

/// The status service with the learner's QoS (`ports`: viewers).
pub(crate) fn status_service(
    node: &Node<Svc>,
    names: &Names,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, RunStatus, ()>, TransportError> {
    latest_qos(node.service_builder(&names.service(STATUS)?).publish_subscribe::<RunStatus>(), MAX_VIEWERS)
        .open_or_create()
        .map_err(ipc("open status service (is a learner of another build serving this run id?)"))
}

/// A viewer's end of a run's status service.
pub struct StatusReader {
    _node: Node<Svc>,
    status: Subscriber<Svc, RunStatus, ()>,
}

impl std::fmt::Debug for StatusReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("StatusReader")
    }
}

impl StatusReader {
    /// Attaches to the status of run `names`, waiting up to `timeout` for its learner.
    pub fn open(names: &Names, timeout: Duration) -> Result<Self, TransportError> {
        let (node, _) = node(&format!("{}top-{}", names.node_prefix(), std::process::id()))?;
        let start = Instant::now();
        loop {
            let opened = node
                .service_builder(&names.service(STATUS)?)
                .publish_subscribe::<RunStatus>()
                .history_size(1)
                .subscriber_max_buffer_size(1)
                .open();
            match opened {
                Ok(svc) => {
                    let status = svc.subscriber_builder().create().map_err(ipc("create status subscriber"))?;
                    return Ok(Self { _node: node, status });
                }
                Err(e) if start.elapsed() >= timeout => {
                    return Err(TransportError::NoLearner {
                        run_id: names.run_id().to_string(),
                        waited: timeout,
                        last: e.to_string(),
                    })
                }
                Err(_) => std::thread::sleep(Duration::from_millis(100)),
            }
        }
    }

    /// The newest status received since the last call, if any.
    pub fn latest(&self) -> Result<Option<RunStatus>, TransportError> {
        let mut newest = None;
        while let Some(s) = self.status.receive().map_err(ipc("receive status"))? {
            newest = Some(*s.payload());
        }
        if let Some(s) = &newest {
            if s.protocol != PROTOCOL_VERSION {
                return Err(TransportError::Protocol { ours: PROTOCOL_VERSION, theirs: s.protocol });
            }
        }
        Ok(newest)
    }
}
