//! The training loop: the only one, for both modes. This file declares the
//! modules and re-exports what callers use; the loop is [`train`](train::train).
//!
//! [`train`](train::train) runs rounds of phases over an [`Experience`] until a stop:
//!
//! 1. **take in** ([`Experience::collect`]): observe transitions until an update is owed;
//! 2. **update**: the updates the replay ratio earned;
//! 3. **publish**: the online weights to actors, every `--publish-every` updates;
//!    then [`Experience::tick`] (credit, heartbeat, late joiners, dead actors);
//! 4. **evaluate**: a greedy evaluation every `--eval-every` env steps;
//! 5. **checkpoint**: every `--checkpoint-every` seconds;
//! 6. **stop**: limits, `--until-solved`, a signal; else wait if nothing happened.
//!
//! Then [`Experience::finish`] stops the actors and drains them, the final
//! evaluation runs and `summary.json` and the final checkpoint are written.
//!
//! - [`in_process`]: one actor in this process ([`run_inline`]).
//! - [`shared_memory`]: actor processes over iceoryx2 ([`run_learner`]).
//! - [`experience`]: the seam between the loop and them.
//! - [`evaluator`]: greedy evaluations, inline or on their own thread.
//! - [`train`]: the loop itself, in phases.
//! - [`intake`]: [`intake::Intake`], the checks and books every batch from an actor
//!   process passes before anything of it is taken in.
//! - [`summary`]: [`Summary`], [`StopReason`], [`RunError`].

pub mod evaluator;
pub mod experience;
pub mod in_process;
pub mod intake;
pub mod shared_memory;
pub mod summary;
pub mod train;

pub use evaluator::Evaluator;
pub use experience::{Experience, Part};
pub use in_process::{default_out_dir, run_inline, InProcess};
pub use shared_memory::{run_env, run_id, run_learner, wire_config, SharedMemory};
pub use summary::{io_err, RunError, StopReason, Summary};
pub use train::{train, Options, Start};
