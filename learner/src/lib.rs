//! # learner
//!
//! The learning half of DQN and the training loop (inline or as the learner process).
//! Reports of finished runs (plots, study, scaling, GIFs) are the `report` crate's.
//!
//! - [`replay`]: [`replay::ReplayBuffer`], a fixed-capacity ring, sampled uniformly or
//!   by priority (`--per`), each slot with its bootstrap discount.
//! - [`nstep`]: [`nstep::Streams`], n-step returns over each actor's stream (`--n-step`).
//! - [`sum_tree`]: [`sum_tree::SumTree`], sum and min trees for prioritized replay.
//! - [`ingest`]: [`ingest::Ingest`], rebuilding frame stacks from actors' single states.
//! - [`targets`]: TD target, double-Q target and losses as pure functions.
//! - [`dqn`]: [`dqn::DqnLearner`], observe → train_pending → update.
//! - [`run`]: [`run::train`], the one training loop, over an [`run::Experience`]:
//!   [`run::run_inline`] (one actor in this process) or [`run::run_learner`] (the
//!   learner process, actors over iceoryx2).
//! - [`intake`]: [`intake::Intake`], the checks and books every received batch passes.
//! - [`checkpoint`]: [`checkpoint::Checkpoint`], `checkpoint.bin` (networks, optimizer, counters).
//! - [`output`]: run directory files (config, metrics, summary), written safely.
//! - [`progress`]: the progress display of a run.
//! - [`tensorboard`]: the run's TensorBoard event file (records, `Event` protobufs).
//! - [`export`]: a checkpoint's policy as safetensors or ONNX (`learner export`).
//! - [`top`]: `learner top`, the live view of a running run from its status service.
//! - [`cli`]: the `learner` command line as a library entry point (an env's own
//!   learner binary is `learner::cli::main` with the env's maker).
//!
//! Data flow: `Transition` → `Ingest` (stack) → `Streams` (n-step) → `ReplayBuffer`
//! → `DqnLearner::update` (priorities back into the buffer) → online parameters → the
//! actor's policy.
#![forbid(unsafe_code)]

pub mod checkpoint;
pub mod cli;
pub mod dqn;
pub mod export;
pub mod ingest;
pub mod intake;
pub mod nstep;
pub mod output;
pub mod progress;
pub mod replay;
pub mod run;
pub mod sum_tree;
pub mod targets;
pub mod tensorboard;
pub mod top;
