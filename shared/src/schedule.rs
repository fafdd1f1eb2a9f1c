//! Exploration schedules: pure functions of the step count.

use serde::{Deserialize, Serialize};

/// How ε, the probability of a random action, evolves.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum EpsilonSchedule {
    /// Fixed ε (the original study: 0.09).
    Constant {
        /// The probability of a random action.
        epsilon: f64,
    },
    /// `end + (start − end)·exp(−steps/decay)`: the PyTorch tutorial's schedule,
    /// the original study's "dynamic ε".
    Exponential {
        /// ε at step 0.
        start: f64,
        /// ε as steps → ∞.
        end: f64,
        /// Steps for the gap to shrink by a factor e.
        decay: f64,
    },
    /// CleanRL's linear schedule: from `start` to `end` over `duration` steps, then flat.
    Linear {
        /// ε at step 0.
        start: f64,
        /// ε from `duration` on.
        end: f64,
        /// Steps of the ramp.
        duration: u64,
    },
}

impl EpsilonSchedule {
    /// ε after `steps` environment steps.
    pub fn value(&self, steps: u64) -> f64 {
        match *self {
            Self::Constant { epsilon } => epsilon,
            Self::Exponential { start, end, decay } => exponential_epsilon(start, end, decay, steps),
            Self::Linear { start, end, duration } => linear_schedule(start, end, duration, steps),
        }
    }
}

/// `end + (start − end)·exp(−steps/decay)`.
pub fn exponential_epsilon(start: f64, end: f64, decay: f64, steps: u64) -> f64 {
    end + (start - end) * (-(steps as f64) / decay).exp()
}

/// Linear interpolation from `start` to `end` over `duration` steps, then `end`.
pub fn linear_schedule(start: f64, end: f64, duration: u64, steps: u64) -> f64 {
    if duration == 0 || steps >= duration {
        return end;
    }
    start + (end - start) * steps as f64 / duration as f64
}

/// Ape-X's per-actor constant ε: `ε_i = base^(1 + α·i/(N−1))`; a single actor gets `base`.
pub fn apex_epsilon(base: f64, alpha: f64, index: usize, num_actors: usize) -> f64 {
    if num_actors <= 1 {
        return base;
    }
    base.powf(1.0 + alpha * index as f64 / (num_actors - 1) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exponential_hand_values() {
        assert_eq!(exponential_epsilon(0.9, 0.05, 1000.0, 0), 0.9);
        // One decay constant in: 0.05 + 0.85/e.
        let e1 = exponential_epsilon(0.9, 0.05, 1000.0, 1000);
        assert!((e1 - (0.05 + 0.85 * (-1.0f64).exp())).abs() < 1e-12);
        assert!((exponential_epsilon(0.9, 0.05, 1000.0, 100_000) - 0.05).abs() < 1e-12);
    }

    #[test]
    fn linear_hand_values() {
        assert_eq!(linear_schedule(1.0, 0.05, 100, 0), 1.0);
        assert!((linear_schedule(1.0, 0.05, 100, 50) - 0.525).abs() < 1e-12);
        assert_eq!(linear_schedule(1.0, 0.05, 100, 100), 0.05);
        assert_eq!(linear_schedule(1.0, 0.05, 100, 1000), 0.05);
        assert_eq!(linear_schedule(1.0, 0.05, 0, 0), 0.05);
    }

    #[test]
    fn apex_hand_values() {
        assert_eq!(apex_epsilon(0.4, 7.0, 0, 8), 0.4);
        assert!((apex_epsilon(0.4, 7.0, 7, 8) - 0.4f64.powi(8)).abs() < 1e-15);
        assert_eq!(apex_epsilon(0.4, 7.0, 0, 1), 0.4);
    }

    #[test]
    fn schedule_dispatch() {
        assert_eq!(EpsilonSchedule::Constant { epsilon: 0.09 }.value(123), 0.09);
        let s = EpsilonSchedule::Linear { start: 1.0, end: 0.0, duration: 10 };
        assert!((s.value(5) - 0.5).abs() < 1e-12);
    }
}
