//! # learner
//!
//! The learning half of DQN and the training loop (inline or as the learner process).
//! Reports of finished runs (plots, study, scaling, GIFs) are the `report` crate's.
//!
//! Grouped by what they serve; no module uses one that uses it back (a leaf first):
//!
//! - [`totals`]: [`totals::RunProgress`] and [`totals::Faults`], the run's totals a
//!   checkpoint keeps (a leaf: used by the checkpoint, the intake and the loop).
//! - [`replay`]: [`replay::ReplayBuffer`], a fixed-capacity ring, sampled uniformly or
//!   by priority (`--per`), each slot with its bootstrap discount.
//!   - [`replay::sum_tree`]: sum and min trees for prioritized replay.
//!   - [`replay::nstep`]: [`replay::nstep::Streams`], n-step returns over each
//!     actor's stream (`--n-step`).
//! - [`dqn`]: [`dqn::DqnLearner`], observe → train_pending → update.
//!   - [`dqn::stacking`]: [`dqn::stacking::Stacker`], rebuilding frame stacks from
//!     actors' single states.
//!   - [`dqn::targets`]: TD target, double-Q target and losses as pure functions.
//!   - `dqn::update`: one update's shards, gradient and optimizer step over the
//!     learner's threads.
//! - [`checkpoint`]: [`checkpoint::Checkpoint`], `checkpoint.bin` (networks, optimizer, counters).
//! - [`resume`]: `--resume DIR`: the run's config from its checkpoint, with what a resume may change.
//! - [`output`]: run directory files (config, metrics, summary), written safely.
//! - [`progress`]: the progress display of a run.
//! - [`tensorboard`]: the run's TensorBoard event file (records, `Event` protobufs).
//! - [`run`]: [`run::train`], the one training loop, over an [`run::Experience`]:
//!   [`run::run_inline`] (one actor in this process) or [`run::run_learner`] (the
//!   learner process, actors over iceoryx2); [`run::intake`], the checks and books
//!   every received batch passes.
//! - [`export`]: a checkpoint's policy as safetensors or ONNX (`learner export`).
//! - [`top`]: `learner top`, the live view of a running run from its status service.
//! - [`cli`]: the `learner` command line as a library entry point (an env's own
//!   learner binary is `learner::cli::main` with the env's maker).
//!
//! Data flow: `Transition` → `Stacker` (stack) → `Streams` (n-step) → `ReplayBuffer`
//! → `DqnLearner::update` (priorities back into the buffer) → online parameters → the
//! actor's policy.
#![forbid(unsafe_code)]

pub mod checkpoint;
pub mod cli;
pub mod dqn;
pub mod export;
pub mod output;
pub mod progress;
pub mod replay;
pub mod resume;
pub mod run;
pub mod tensorboard;
pub mod top;
pub mod totals;
