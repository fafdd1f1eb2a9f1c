//! The bridge: carries one run's traffic between hosts over zenoh, so actors on
//! other machines feed one learner while iceoryx2 stays the transport inside each
//! host (actors and learner are unchanged, and still zero-copy locally).
//!
//! Run it once per host:
//! - on the learner's host, `bridge --listen tcp/0.0.0.0:PORT --run-id ID`
//!   ([`learner_host`]): it reads the learner's weights and control from iceoryx2 and
//!   sends them to every actor host, and publishes the remote actors' batches on
//!   their `transitions/<i>` services as they came;
//! - on each actor host, `bridge --connect tcp/HOST:PORT --actors N`
//!   ([`actor_host`]): it joins the run, stands in for the learner towards the local
//!   actors (creates the run's services, publishes config, weights and control) and
//!   forwards their batches.
//!
//! Messages are the `link::wire` bytes behind a small versioned header
//! ([`frame`]). Flow control stays end to end: an actor's credit comes from the
//! learner's control, which the bridges pass on unchanged but for the heartbeat.
//! Nothing is lost silently: see [`actor_host`] for resending over a link that
//! broke, and [`learner_host`] for how a batch that never came is counted as
//! dropped, per host.
//!
//! The zenoh link is behind the `remote` cargo feature; without it only [`frame`]
//! and [`timing`] are built.
//!
//! Errors ([`BridgeError`]) carry their causes as sources and do not repeat them in
//! their messages: print them with the chain (`{:#}` of anyhow, as `bridge` does).
#![forbid(unsafe_code)]

pub mod frame;
pub mod timing;

#[cfg(feature = "remote")]
pub mod actor_host;
#[cfg(feature = "remote")]
pub mod learner_host;
#[cfg(feature = "remote")]
pub mod net;

use std::time::Duration;

/// Errors of a bridge.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// The local iceoryx2 side failed.
    #[error(transparent)]
    Transport(#[from] link::TransportError),
    /// zenoh failed.
    #[error("zenoh: {what}{hint}")]
    Zenoh {
        /// What was being done.
        what: String,
        /// zenoh's error.
        source: Box<dyn std::error::Error + Send + Sync>,
        /// What may be behind it, with a leading space and in brackets (or nothing).
        hint: &'static str,
    },
    /// A flag's value is not usable.
    #[error(transparent)]
    Usage(#[from] UsageError),
    /// The other side refused us or speaks another version.
    #[error(transparent)]
    Refused(#[from] Refusal),
    /// No learner host answered, or it fell silent.
    #[error(transparent)]
    NoPeer(#[from] NoPeer),
    /// A report could not be written.
    #[error("cannot write {path}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// A flag's value the bridge cannot use (exit 2).
#[derive(Debug, thiserror::Error)]
pub enum UsageError {
    /// `--actors` outside 1..=MAX_ACTORS.
    #[error("invalid value '{value}' for --actors: expected 1 to {max}")]
    Actors {
        /// What was given.
        value: u32,
        /// The most actors a run has.
        max: usize,
    },
    /// `--run-id` is not a usable run id.
    #[error("invalid value for --run-id")]
    RunId(#[source] link::TransportError),
    /// An endpoint that is not `tcp/HOST:PORT`.
    #[error("invalid value '{endpoint}' for {flag}: expected tcp/HOST:PORT, e.g. tcp/10.0.0.1:7447")]
    Endpoint {
        /// `--listen` or `--connect`.
        flag: &'static str,
        /// What was given.
        endpoint: String,
    },
    /// A duration flag no duration holds.
    #[error(transparent)]
    Seconds(#[from] shared::config::ConfigError),
    /// `--listen` without `--run-id`.
    #[error("--listen needs --run-id: the run id of the learner to serve")]
    ListenWithoutRunId,
    /// Neither `--listen` nor `--connect`.
    #[error("give --listen ENDPOINT, or --connect ENDPOINT --actors N")]
    NoRole,
}

/// The learner host refused this host, or answered what cannot be used (exit 3).
#[derive(Debug, thiserror::Error)]
pub enum Refusal {
    /// The learner's config names no network this side can build.
    #[error("the learner's config describes no valid network")]
    NoNetwork,
    /// The join was answered with another kind of message.
    #[error("the learner host answered the join with something else")]
    NotAWelcome,
    /// The answer could not be read.
    #[error("the learner host's answer")]
    Answer(#[source] frame::FrameError),
    /// The learner host said no; its reason as it sent it.
    #[error("the learner host refused this host: {0}")]
    ByHost(String),
}

/// No learner host to serve (exit 1).
#[derive(Debug, thiserror::Error)]
pub enum NoPeer {
    /// The zenoh session to the learner host could not open.
    #[error("no learner host answered at {endpoint} within {timeout:.0?}: start `bridge --listen` there first")]
    Unreachable {
        /// `--connect`'s endpoint.
        endpoint: String,
        /// `--timeout`.
        timeout: Duration,
        /// zenoh's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// Connected, but nobody answered the join.
    #[error("connected to {endpoint}, but no learner host bridge answered for run {run} within {timeout:.0?}")]
    NoAnswer {
        /// `--connect`'s endpoint.
        endpoint: String,
        /// The run asked for (`*`: any).
        run: String,
        /// `--timeout`.
        timeout: Duration,
    },
    /// The learner's control stopped coming.
    #[error("no word from the learner's host for {0:.0?} (--link-timeout); stopped serving the local actors")]
    Silent(Duration),
}

impl BridgeError {
    /// The process exit status: 2 for bad flags, 3 for a peer of another version or a
    /// refused join (as the actors use), 1 otherwise.
    pub fn exit_code(&self) -> i32 {
        match self {
            Self::Usage(_) => 2,
            Self::Refused(_) => 3,
            Self::Transport(link::TransportError::Protocol { .. }) => 3,
            _ => 1,
        }
    }
}
