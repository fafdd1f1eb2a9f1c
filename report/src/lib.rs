//! # report
//!
//! What a person looks at after runs, read only from the files runs wrote; nothing
//! here runs inside training or reaches into the training loop.
//!
//! - [`plot`]: `learning_curve.png` of a run (return per episode, running mean,
//!   mean ± std), `rss.png` of a soak; [`plot::ReportError`], the reports' error.
//! - [`study`]: the report of the study reproduction (`scripts/experiments.sh`).
//! - [`scaling`]: the report of an actor-count sweep (`scripts/scale_actors.sh`).
//! - [`soak`]: the report of a soak under kills (`scripts/soak.sh`).
//! - [`tune`]: the report of a settings sweep by time-to-solve (`scripts/tune.sh`).
//! - [`curves`]: runs compared at equal env steps, mean ± std over seeds (MinAtar,
//!   Atari: episodes of every length).
//! - [`stats`]: IQM, bootstrap confidence intervals, probability of improvement.
//! - [`record`]: a greedy episode of a policy network as an animated GIF.
//! - [`cli`]: the report commands, shared by the `report` binary and `learner`'s aliases.
//!
//! Data flow: run directories (metrics.csv, evals.csv, summary.json, actor-*.json) →
//! readers → tables (CSV, Markdown) and figures (PNG).
#![forbid(unsafe_code)]

pub mod cli;
pub mod curves;
pub mod plot;
pub mod record;
pub mod scaling;
pub mod soak;
pub mod stats;
pub mod study;
pub mod tune;
