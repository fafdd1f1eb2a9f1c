//! [`PriorityConfig`]: prioritized experience replay (proportional, Schaul et al. 2016).

use clap::{Args, ValueEnum};
use serde::{Deserialize, Serialize};

use super::{invalid, ConfigError};

/// Where a new transition's priority comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PerInit {
    /// The largest priority given so far (Schaul et al.): every new transition is
    /// sampled soon at least once.
    Max,
    /// The priority the actor computed with its own network when it sent the step
    /// (Ape-X, Horgan et al. 2018): its one-step |TD error|, carried on the wire.
    Actor,
}

/// Prioritized replay: transition `i` is sampled with probability `p_i^α / Σ p^α`,
/// `p_i = |δ_i| + ε`, and its loss weighted by `(N·P(i))^−β / max_j (N·P(j))^−β`,
/// β annealed linearly from START to END over the run's env-step budget.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
pub struct PriorityConfig {
    /// Prioritized replay (proportional, with a sum tree and importance-sampling weights).
    #[arg(long)]
    pub per: bool,
    /// How strongly priorities skew sampling: 0 is uniform, 1 fully proportional.
    #[arg(long, default_value_t = 0.6, value_name = "A")]
    pub per_alpha: f64,
    /// Importance-sampling exponent β, annealed from START to END over the env-step
    /// budget (--env-steps, else 100000).
    #[arg(long, value_delimiter = ',', default_value = "0.4,1.0", value_name = "START,END")]
    pub per_beta: Vec<f64>,
    /// Added to |δ| so no transition's priority is 0.
    #[arg(long, default_value_t = 1e-6, value_name = "E")]
    pub per_eps: f64,
    /// Where a new transition's priority comes from.
    #[arg(long, value_enum, default_value_t = PerInit::Max)]
    pub per_init: PerInit,
}

impl Default for PriorityConfig {
    fn default() -> Self {
        Self { per: false, per_alpha: 0.6, per_beta: vec![0.4, 1.0], per_eps: 1e-6, per_init: PerInit::Max }
    }
}

impl PriorityConfig {
    /// β after `steps` of a budget of `budget` env steps.
    pub fn beta(&self, steps: u64, budget: u64) -> f64 {
        let (start, end) = (self.per_beta[0], self.per_beta[1]);
        let frac = if budget == 0 { 1.0 } else { (steps as f64 / budget as f64).min(1.0) };
        start + (end - start) * frac
    }

    /// Whether actors compute the priorities of what they send.
    pub fn actor_priorities(&self) -> bool {
        self.per && self.per_init == PerInit::Actor
    }

    /// Checks every value, naming the first bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.per_alpha >= 0.0 && self.per_alpha <= 1.0) {
            return Err(invalid("--per-alpha", self.per_alpha, "an exponent in [0, 1]"));
        }
        let beta = self.per_beta.iter().map(ToString::to_string).collect::<Vec<_>>().join(",");
        if self.per_beta.len() != 2 || !self.per_beta.iter().all(|b| (0.0..=1.0).contains(b)) {
            return Err(invalid("--per-beta", beta, "START,END, each in [0, 1] (e.g. 0.4,1.0)"));
        }
        if !(self.per_eps > 0.0 && self.per_eps.is_finite()) {
            return Err(invalid("--per-eps", self.per_eps, "a number > 0"));
        }
        if self.per_init == PerInit::Actor && !self.per {
            return Err(invalid("--per-init", "actor", "--per as well (priorities need prioritized replay)"));
        }
        Ok(())
    }
}
