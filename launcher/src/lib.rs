//! # launcher
//!
//! Starts a run's processes and keeps them running: what `scripts/train.sh` and
//! `scripts/remote_actors.sh` run (they only build and call the `launch` binary).
//!
//! - [`rules`]: when a dead process is started again and after how long (pure, unit-tested).
//! - [`plan`]: what `launch train` runs, from its command line.
//! - [`gym`]: `--gym ENV_ID`, Python actors of a Gymnasium env: its spec, asked of
//!   `scripts/gym_actor.py` before anything starts.
//! - [`supervise`]: `launch train`: the learner, N local actors and the bridge for
//!   remote ones, restarted and resumed by the rules, stopped on Ctrl-C.
//! - [`remote`]: `launch actors`: an actor host of a learner on another machine.
//!
//! It knows nothing of training or of the transport: it reads only the run
//! directory's `config.json` (to resume) and the bridge's `ready.json`.
#![forbid(unsafe_code)]

pub mod gym;
pub mod plan;
pub mod remote;
pub mod rules;
pub mod supervise;
