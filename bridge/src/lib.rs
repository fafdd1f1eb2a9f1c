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
//! is built.
#![forbid(unsafe_code)]

pub mod frame;

#[cfg(feature = "remote")]
pub mod actor_host;
#[cfg(feature = "remote")]
pub mod learner_host;
#[cfg(feature = "remote")]
pub mod net;

/// Errors of a bridge.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// The local iceoryx2 side failed.
    #[error(transparent)]
    Transport(#[from] link::TransportError),
    /// zenoh failed.
    #[error("zenoh: {what}: {detail}")]
    Zenoh {
        /// What was being done.
        what: String,
        /// zenoh's error.
        detail: String,
    },
    /// A flag's value is not usable.
    #[error("{0}")]
    Usage(String),
    /// The other side refused us or speaks another version.
    #[error("{0}")]
    Refused(String),
    /// No learner host answered.
    #[error("{0}")]
    NoPeer(String),
    /// A report could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        source: std::io::Error,
    },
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
