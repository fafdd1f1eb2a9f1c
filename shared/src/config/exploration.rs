//! [`ExplorationConfig`]: the ε schedule flags.

use clap::Args;
use serde::{Deserialize, Serialize};

use super::{invalid, ConfigError};
use crate::schedule::EpsilonSchedule;

/// Exploration: at most one of the three schedule flags; without any, the linear default.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
pub struct ExplorationConfig {
    /// Constant ε (the original study: 0.09).
    #[arg(long, value_name = "EPS", conflicts_with_all = ["epsilon_decay", "epsilon_linear", "epsilon_apex"])]
    pub epsilon: Option<f64>,
    /// Ape-X per-actor constant ε_i = 0.4^(1 + 7·i/(N−1)) over the N actors (multi-process runs).
    #[arg(long, conflicts_with_all = ["epsilon_decay", "epsilon_linear"])]
    pub epsilon_apex: bool,
    /// Exponential decay END + (START−END)·exp(−steps/DECAY), the original's "dynamic ε"
    /// (steps of all actors together: each of N actors decays with DECAY/N of its own).
    #[arg(long, value_name = "START,END,DECAY", value_delimiter = ',', conflicts_with = "epsilon_linear")]
    pub epsilon_decay: Option<Vec<f64>>,
    /// Linear decay from START to END over STEPS env steps of all actors together (each of
    /// N actors over STEPS/N of its own), then flat [default: 1.0,0.05,10000].
    #[arg(long, value_name = "START,END,STEPS", value_delimiter = ',')]
    pub epsilon_linear: Option<Vec<f64>>,
}

impl ExplorationConfig {
    /// The schedule these flags describe.
    pub fn schedule(&self) -> Result<EpsilonSchedule, ConfigError> {
        let prob = |flag, v: f64| {
            if (0.0..=1.0).contains(&v) {
                Ok(v)
            } else {
                Err(invalid(flag, v, "a probability in [0, 1]"))
            }
        };
        if let Some(e) = self.epsilon {
            return Ok(EpsilonSchedule::Constant { epsilon: prob("--epsilon", e)? });
        }
        if self.epsilon_apex {
            // Actor 0's value; each actor derives its own from its index (see `wire`).
            return Ok(EpsilonSchedule::Constant { epsilon: APEX_BASE });
        }
        if let Some(v) = &self.epsilon_decay {
            let (start, end, decay) = triple(v, "--epsilon-decay")?;
            if decay <= 0.0 {
                return Err(invalid("--epsilon-decay", decay, "DECAY > 0 steps"));
            }
            return Ok(EpsilonSchedule::Exponential {
                start: prob("--epsilon-decay", start)?,
                end: prob("--epsilon-decay", end)?,
                decay,
            });
        }
        let (start, end, steps) = match &self.epsilon_linear {
            Some(v) => triple(v, "--epsilon-linear")?,
            None => (1.0, 0.05, 10_000.0),
        };
        if steps < 0.0 || steps.fract() != 0.0 {
            return Err(invalid("--epsilon-linear", steps, "STEPS a whole number >= 0"));
        }
        Ok(EpsilonSchedule::Linear {
            start: prob("--epsilon-linear", start)?,
            end: prob("--epsilon-linear", end)?,
            duration: steps as u64,
        })
    }
}

/// Ape-X's base ε.
pub const APEX_BASE: f64 = 0.4;
/// Ape-X's α.
pub const APEX_ALPHA: f64 = 7.0;

fn triple(v: &[f64], flag: &'static str) -> Result<(f64, f64, f64), ConfigError> {
    match v {
        [a, b, c] => Ok((*a, *b, *c)),
        _ => Err(invalid(flag, format!("{v:?}"), "three comma-separated numbers")),
    }
}
