//! # link
//!
//! Everything that crosses a process boundary, and nothing else:
//!
//! - [`wire`]: the `#[repr(C)]` types in shared memory ([`wire::BatchHeader`] and its records,
//!   [`wire::WeightsHeader`], [`wire::WireConfig`], [`wire::Control`]) and the protocol version.
//! - [`validate`]: the checks every received batch passes (untrusted input).
//! - [`books`]: the learner's protocol books: batch acceptance, incarnations, stale
//!   batches, `seq` gaps and the exact sent = received + dropped arithmetic. Pure.
//! - [`credit`]: flow control by credit, the actor's window and the learner's rule. Pure.
//! - [`names`]: a run's service names (`zcdqn/<run id>/…`).
//! - [`learner_ports`], [`actor_ports`], [`bridge_ports`]: the iceoryx2 ports of each
//!   role; role code sees their small methods, never iceoryx2 types.
//! - [`eval_ports`]: evaluation outside the learner: [`EvalClient`] asks, an evaluator
//!   process's [`EvalServer`] answers.
//! - [`status`]: the run's status service ([`status::RunStatus`]) that `learner top` reads.
//! - [`node`]: what the ports share (node, termination flag, dead-process cleanup, QoS).
//! - [`error`]: [`TransportError`], keeping iceoryx2's error as its source.
//! - [`config`]: [`DistributedConfig`], the multi-process run's flags.
//!
//! Data flow: an actor writes transitions into a loaned batch sample (records of the
//! run's observation size) and
//! sends it on `transitions/<index>` while its [`credit::Window`] allows; the learner
//! receives it in place, [`validate`]s it, [`books::Books::admit`]s it and hands the
//! credit back in [`wire::Control`]; weights go the other way as one `[f32]` sample.

pub mod actor_ports;
pub mod books;
pub mod bridge_ports;
pub mod config;
pub mod credit;
pub mod error;
pub mod eval_ports;
pub mod learner_ports;
pub mod names;
pub mod node;
pub mod status;
pub mod validate;
pub mod wire;

pub use actor_ports::{ActorLink, ActorPorts, SendHeader, WeightPorts, WeightsSample, WEIGHTS_MAX_BORROWED};
pub use bridge_ports::{BridgeSlot, LearnerView};
pub use config::{DistributedConfig, EvaluatorKind, MIN_WINDOW_BATCHES};
pub use error::TransportError;
pub use eval_ports::{EvalClient, EvalServer};
pub use learner_ports::{Capacity, LearnerPorts};
pub use names::{leaf, random_run_id, Names};
pub use node::{cleanup_dead_processes, DeadProcess};
pub use status::{ActorStatus, RunStatus, StatusReader};
