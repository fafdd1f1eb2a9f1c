//! [`TransportError`]: what can go wrong crossing a process boundary.

use std::time::Duration;

use crate::wire::PROTOCOL_VERSION;

/// Transport failures, each naming what was being done.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// An iceoryx2 call failed.
    #[error("iceoryx2: {what}: {error}")]
    Ipc {
        /// The operation.
        what: String,
        /// iceoryx2's error.
        error: Box<dyn std::error::Error + Send + Sync + 'static>,
    },
    /// No learner published a config for this run id in time.
    #[error("no learner for run id {run_id:?} within {waited:.1?}: start `learner train --run-id {run_id}` first, or check the run id (last attempt: {last})")]
    NoLearner {
        /// The run id.
        run_id: String,
        /// How long the actor waited.
        waited: Duration,
        /// What the last attempt to open the learner's services said.
        last: String,
    },
    /// The peer speaks another protocol version.
    #[error("protocol version mismatch: this actor speaks {ours}, the learner {theirs}")]
    Protocol {
        /// Ours.
        ours: u32,
        /// Theirs.
        theirs: u32,
    },
    /// The learner's config has another layout than this build's (its protocol version
    /// differs, so its version field cannot be read).
    #[error("the learner of run id {run_id:?} speaks another protocol version (its config type differs from this actor's, protocol {PROTOCOL_VERSION}): run actor and learner of the same build")]
    WireTypes {
        /// The run id.
        run_id: String,
    },
    /// The run id cannot be part of a service name.
    #[error("invalid run id {0:?}: use 1 to 64 letters, digits, '-' or '_'")]
    RunId(String),
    /// A live learner already serves the run id.
    #[error("another learner is serving run id {0:?}: use another --run-id, or stop that learner")]
    LearnerExists(String),
    /// SIGINT or SIGTERM arrived while waiting.
    #[error("interrupted by a termination signal")]
    Interrupted,
}

/// Wraps an iceoryx2 (or OS) error as [`TransportError::Ipc`], naming the operation.
pub(crate) fn ipc<E: std::error::Error + Send + Sync + 'static>(
    what: impl Into<String>,
) -> impl FnOnce(E) -> TransportError {
    let what = what.into();
    move |e| TransportError::Ipc { what, error: Box::new(e) }
}
