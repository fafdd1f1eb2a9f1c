//! `learner train --resume DIR`: the run's config as its checkpoint saved it, with
//! what a resume may change applied ([`Overrides`]), and the checkpoint itself.

use std::path::{Path, PathBuf};

use link::DistributedConfig;
use shared::config::{RunConfig, TrainConfig};

use crate::checkpoint::{Checkpoint, CheckpointError};

/// The flags that may be given with `--resume` (clap ids; the rest come from the
/// checkpoint).
pub const RESUMABLE: &[&str] = &[
    "resume",
    "quiet",
    "actors",
    "checkpoint_every",
    "checkpoint_replay",
    "episodes",
    "env_steps",
    "max_seconds",
    "until_solved",
];

/// Why a run cannot be resumed as asked (exit 2).
#[derive(Debug, thiserror::Error)]
pub enum ResumeError {
    /// A flag the checkpoint fixes was given.
    #[error(
        "--{} cannot be given with --resume: the run's checkpoint fixes it (allowed: --actors, \
         --checkpoint-every, --checkpoint-replay, --episodes, --env-steps, --max-seconds, --until-solved)",
        flag.replace('_', "-")
    )]
    Fixed {
        /// The flag's clap id.
        flag: String,
    },
    /// The directory has no checkpoint.
    #[error(
        "invalid value '{}' for --resume: no checkpoint.bin in it (expected the directory of a run that \
         wrote one, every --checkpoint-every seconds and at the end)",
        dir.display()
    )]
    NoCheckpoint {
        /// `--resume`'s directory.
        dir: PathBuf,
    },
    /// The checkpoint cannot be read.
    #[error("--resume: {0}")]
    Load(CheckpointError),
    /// The checkpoint's config cannot be continued.
    #[error("--resume: checkpoint {}: its config {problem}", path.display())]
    Config {
        /// The checkpoint.
        path: PathBuf,
        /// What is wrong with its config.
        problem: ConfigProblem,
    },
}

/// What is wrong with a checkpoint's saved config.
#[derive(Debug, thiserror::Error)]
pub enum ConfigProblem {
    /// Not JSON.
    #[error("is not JSON ({0})")]
    NotJson(serde_json::Error),
    /// Of an `--inline` run.
    #[error("is not of a multi-process run (an --inline run cannot be resumed)")]
    NotMultiprocess,
    /// Its `train` part does not parse.
    #[error("has no valid \"train\" ({0})")]
    Train(serde_json::Error),
    /// Its `distributed` part does not parse.
    #[error("has no valid \"distributed\" ({0})")]
    Distributed(serde_json::Error),
}

/// What the flags given with `--resume` change: each `Some` replaces the saved value.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// The stopping flags (`--episodes`, `--env-steps`, `--max-seconds`,
    /// `--until-solved`), replaced together when any is given.
    pub stopping: Option<RunConfig>,
    /// `--checkpoint-every`.
    pub checkpoint_every: Option<f64>,
    /// `--checkpoint-replay` (it can only be turned on).
    pub checkpoint_replay: bool,
    /// `--actors`.
    pub actors: Option<u32>,
}

/// The checkpoint of the run in `dir`, and the run's config and distributed config
/// from it with `overrides` applied (output into `dir`).
pub fn resume(dir: &Path, overrides: &Overrides) -> Result<(Checkpoint, TrainConfig, DistributedConfig), ResumeError> {
    let path = dir.join("checkpoint.bin");
    if !path.is_file() {
        return Err(ResumeError::NoCheckpoint { dir: dir.to_owned() });
    }
    let ck = Checkpoint::load(&path).map_err(ResumeError::Load)?;
    let bad = |problem| ResumeError::Config { path: path.clone(), problem };
    let saved: serde_json::Value = serde_json::from_str(&ck.config_json).map_err(|e| bad(ConfigProblem::NotJson(e)))?;
    if saved["mode"] != "multiprocess" {
        return Err(bad(ConfigProblem::NotMultiprocess));
    }
    let mut config: TrainConfig =
        serde_json::from_value(saved["train"].clone()).map_err(|e| bad(ConfigProblem::Train(e)))?;
    let mut distributed: DistributedConfig =
        serde_json::from_value(saved["distributed"].clone()).map_err(|e| bad(ConfigProblem::Distributed(e)))?;
    distributed.run_id = saved["run_id"].as_str().map(str::to_string).or(distributed.run_id);
    if let Some(r) = &overrides.stopping {
        config.run.episodes = r.episodes;
        config.run.env_steps = r.env_steps;
        config.run.max_seconds = r.max_seconds;
        config.run.until_solved = r.until_solved;
    }
    if let Some(every) = overrides.checkpoint_every {
        config.run.checkpoint_every = every;
    }
    config.run.checkpoint_replay |= overrides.checkpoint_replay;
    if let Some(actors) = overrides.actors {
        distributed.actors = actors;
    }
    config.run.out = Some(dir.to_owned());
    Ok((ck, config, distributed))
}
