//! # learner
//!
//! The learning half of DQN, and the inline training mode.
//!
//! - [`replay`]: [`replay::ReplayBuffer`], a fixed-capacity ring with uniform sampling.
//! - [`ingest`]: [`ingest::Ingest`], rebuilding frame stacks from actors' single states.
//! - [`targets`]: TD target, double-Q target and losses as pure functions.
//! - [`dqn`]: [`dqn::DqnLearner`], observe → train_pending → update.
//! - [`run`]: [`run::train`], the one training loop, over an [`run::Experience`]:
//!   [`run::run_inline`] (one actor in this process) or [`run::run_learner`] (the
//!   learner process, actors over iceoryx2).
//! - [`intake`]: [`intake::Intake`], the checks and books every received batch passes.
//! - [`checkpoint`]: [`checkpoint::Checkpoint`], `checkpoint.bin` (networks, optimizer, counters).
//! - [`scaling`]: the report of an actor-count sweep (`scripts/scale_actors.sh`).
//! - [`stats`]: IQM, bootstrap confidence intervals, probability of improvement.
//! - [`study`]: the report of the study reproduction (`scripts/experiments.sh`).
//! - [`record`]: a greedy episode as an animated GIF.
//! - [`output`]: run directory files (config, metrics, summary), written safely.
//!
//! Data flow: `Transition` → `Ingest` (stack) → `ReplayBuffer` → `DqnLearner::update`
//! → online parameters → the actor's policy.
#![forbid(unsafe_code)]

pub mod checkpoint;
pub mod dqn;
pub mod ingest;
pub mod intake;
pub mod output;
pub mod plot;
pub mod progress;
pub mod record;
pub mod replay;
pub mod run;
pub mod scaling;
pub mod stats;
pub mod study;
pub mod targets;
