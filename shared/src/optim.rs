//! Optimizers over a flat parameter buffer, matching PyTorch's update rules.
//!
//! Both keep their state in flat buffers of the parameters' length, so the state is
//! as easy to checkpoint as the network itself.

use serde::{Deserialize, Serialize};

/// Which optimizer, and its hyperparameters.
// Externally tagged (serde's default), so binary formats such as bincode can read it back.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OptimizerSpec {
    /// `torch.optim.RMSprop` without momentum or centering:
    /// `v ← αv + (1−α)g²; p ← p − lr·g/(√v + eps)`.
    Rmsprop {
        /// Learning rate (PyTorch default 0.01).
        lr: f32,
        /// Smoothing constant α (PyTorch default 0.99).
        alpha: f32,
        /// Added to the denominator (PyTorch default 1e-8).
        eps: f32,
    },
    /// `torch.optim.Adam` without weight decay or amsgrad.
    Adam {
        /// Learning rate (PyTorch default 1e-3).
        lr: f32,
        /// First-moment decay (PyTorch default 0.9).
        beta1: f32,
        /// Second-moment decay (PyTorch default 0.999).
        beta2: f32,
        /// Added to the denominator (PyTorch default 1e-8).
        eps: f32,
    },
}

impl OptimizerSpec {
    /// RMSprop with PyTorch's defaults except the learning rate.
    pub fn rmsprop(lr: f32) -> Self {
        Self::Rmsprop { lr, alpha: 0.99, eps: 1e-8 }
    }

    /// Adam with PyTorch's defaults except the learning rate.
    pub fn adam(lr: f32) -> Self {
        Self::Adam { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8 }
    }
}

/// An optimizer's state for one parameter buffer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Optimizer {
    spec: OptimizerSpec,
    /// Steps taken so far (Adam's bias correction uses it).
    steps: u64,
    /// RMSprop's square average, or Adam's second moment.
    v: Vec<f32>,
    /// Adam's first moment (empty for RMSprop).
    m: Vec<f32>,
}

impl Optimizer {
    /// Fresh state (zero moments) for `num_params` parameters.
    pub fn new(spec: OptimizerSpec, num_params: usize) -> Self {
        let m = match spec {
            OptimizerSpec::Adam { .. } => vec![0.0; num_params],
            OptimizerSpec::Rmsprop { .. } => Vec::new(),
        };
        Self { spec, steps: 0, v: vec![0.0; num_params], m }
    }

    /// The hyperparameters.
    pub fn spec(&self) -> OptimizerSpec {
        self.spec
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Whether this state is for `num_params` parameters (a restored state is checked
    /// before use, so a damaged one is refused instead of panicking in [`Self::step`]).
    pub fn fits(&self, num_params: usize) -> bool {
        let m_len = match self.spec {
            OptimizerSpec::Adam { .. } => num_params,
            OptimizerSpec::Rmsprop { .. } => 0,
        };
        self.v.len() == num_params && self.m.len() == m_len
    }

    /// One update of `params` with gradient `grad`.
    ///
    /// # Panics
    /// If the lengths differ from the state's.
    pub fn step(&mut self, params: &mut [f32], grad: &[f32]) {
        assert_eq!(params.len(), self.v.len(), "optimizer: params length");
        assert_eq!(grad.len(), self.v.len(), "optimizer: grad length");
        self.steps += 1;
        match self.spec {
            OptimizerSpec::Rmsprop { lr, alpha, eps } => {
                for ((p, &g), v) in params.iter_mut().zip(grad).zip(&mut self.v) {
                    *v = alpha * *v + (1.0 - alpha) * g * g;
                    *p -= lr * g / (v.sqrt() + eps);
                }
            }
            OptimizerSpec::Adam { lr, beta1, beta2, eps } => {
                let t = self.steps as i32;
                let bc1 = 1.0 - beta1.powi(t);
                let bc2 = 1.0 - beta2.powi(t);
                let step_size = lr / bc1;
                let bc2_sqrt = bc2.sqrt();
                for (((p, &g), v), m) in params.iter_mut().zip(grad).zip(&mut self.v).zip(&mut self.m) {
                    *m = beta1 * *m + (1.0 - beta1) * g;
                    *v = beta2 * *v + (1.0 - beta2) * g * g;
                    // PyTorch's form: p -= (lr / bc1) * m / (sqrt(v) / sqrt(bc2) + eps).
                    *p -= step_size * *m / (v.sqrt() / bc2_sqrt + eps);
                }
            }
        }
    }
}

/// Clamps every gradient element to `[-limit, limit]` (the original study used 1,
/// as `param.grad.data.clamp_(-1, 1)`).
pub fn clamp_gradients(grad: &mut [f32], limit: f32) {
    for g in grad {
        *g = g.clamp(-limit, limit);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rmsprop_matches_hand_computed_steps() {
        let mut opt = Optimizer::new(OptimizerSpec::rmsprop(0.01), 2);
        let mut p = [1.0f32, -2.0];
        opt.step(&mut p, &[0.5, -1.0]);
        // v = 0.01·g² → √v = 0.1·|g|, so the first step moves each parameter by lr/0.1 = 0.1·sign(g).
        assert!((p[0] - 0.9).abs() < 1e-6 && (p[1] + 1.9).abs() < 1e-6, "{p:?}");
        opt.step(&mut p, &[0.5, 0.0]);
        // v0 = 0.99·0.0025 + 0.01·0.25 = 0.004975, step = 0.01·0.5/√0.004975.
        let expected = 0.9 - 0.01 * 0.5 / (0.004975f32.sqrt() + 1e-8);
        assert!((p[0] - expected).abs() < 1e-6, "{} vs {expected}", p[0]);
        assert!((p[1] + 1.9).abs() < 1e-6);
    }

    #[test]
    fn adam_matches_hand_computed_steps() {
        let mut opt = Optimizer::new(OptimizerSpec::adam(0.001), 1);
        let mut p = [0.0f32];
        // With bias correction, Adam's first step is lr·sign(g).
        opt.step(&mut p, &[3.0]);
        assert!((p[0] + 0.001).abs() < 1e-7, "{}", p[0]);
        // Second step by hand: m = 0.9·0.3 + 0.1·1 = 0.37, v = 0.999·0.009 + 0.001·1 = 0.009991.
        opt.step(&mut p, &[1.0]);
        let m_hat = 0.37 / (1.0 - 0.81);
        let v_hat = 0.009991f64 / (1.0 - 0.998001);
        let expected = -0.001 - 0.001 * m_hat / (v_hat.sqrt() + 1e-8);
        assert!((f64::from(p[0]) - expected).abs() < 1e-6, "{} vs {expected}", p[0]);
        assert_eq!(opt.steps(), 2);
    }

    #[test]
    fn clamp_limits_each_element() {
        let mut g = [-3.0, -0.5, 0.0, 0.7, 12.0];
        clamp_gradients(&mut g, 1.0);
        assert_eq!(g, [-1.0, -0.5, 0.0, 0.7, 1.0]);
    }
}
