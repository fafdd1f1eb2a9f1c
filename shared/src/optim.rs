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
        assert_eq!(grad.len(), self.v.len(), "optimizer: grad length");
        let n = params.len();
        for mut slice in self.slices(params, n.max(1)) {
            slice.apply(grad);
        }
    }

    /// Starts one update and splits it into slices of `chunk` parameters (the last may
    /// be shorter), each with its part of the state, so the slices can be updated on
    /// different threads: applying every slice is exactly [`Self::step`].
    ///
    /// # Panics
    /// If `params`' length differs from the state's, or `chunk` is 0.
    pub fn slices<'a>(&'a mut self, params: &'a mut [f32], chunk: usize) -> Vec<OptSlice<'a>> {
        assert_eq!(params.len(), self.v.len(), "optimizer: params length");
        assert!(chunk > 0, "optimizer: chunk of 0 parameters");
        self.steps += 1;
        let coeffs = match self.spec {
            OptimizerSpec::Rmsprop { lr, alpha, eps } => Coeffs::Rmsprop { lr, alpha, eps },
            OptimizerSpec::Adam { lr, beta1, beta2, eps } => {
                let t = self.steps as i32;
                let bc2 = 1.0 - beta2.powi(t);
                Coeffs::Adam { step_size: lr / (1.0 - beta1.powi(t)), bc2_sqrt: bc2.sqrt(), beta1, beta2, eps }
            }
        };
        let mut out = Vec::with_capacity(params.len().div_ceil(chunk));
        let (mut params, mut v, mut m) = (params, self.v.as_mut_slice(), self.m.as_mut_slice());
        let mut offset = 0;
        while !params.is_empty() {
            let k = chunk.min(params.len());
            let (p, p_rest) = params.split_at_mut(k);
            let (vs, v_rest) = v.split_at_mut(k);
            let (ms, m_rest) = m.split_at_mut(k.min(m.len()));
            out.push(OptSlice { coeffs, offset, params: p, v: vs, m: ms });
            (params, v, m, offset) = (p_rest, v_rest, m_rest, offset + k);
        }
        out
    }
}

/// One step's coefficients, the same for every slice.
#[derive(Debug, Clone, Copy)]
enum Coeffs {
    Rmsprop { lr: f32, alpha: f32, eps: f32 },
    Adam { step_size: f32, bc2_sqrt: f32, beta1: f32, beta2: f32, eps: f32 },
}

/// A slice of one optimizer step ([`Optimizer::slices`]): parameters
/// `offset..offset + len` and their state.
#[derive(Debug)]
pub struct OptSlice<'a> {
    coeffs: Coeffs,
    offset: usize,
    params: &'a mut [f32],
    v: &'a mut [f32],
    m: &'a mut [f32],
}

impl OptSlice<'_> {
    /// Index of the slice's first parameter.
    pub fn offset(&self) -> usize {
        self.offset
    }

    /// The slice's parameters.
    pub fn range(&self) -> std::ops::Range<usize> {
        self.offset..self.offset + self.params.len()
    }

    /// Updates the slice with the whole gradient `grad` (its part `self.range()` is read).
    pub fn apply(&mut self, grad: &[f32]) {
        self.apply_own(&grad[self.range()]);
    }

    /// Updates the slice with its own part of the gradient (`grad.len()` = the slice's length).
    ///
    /// # Panics
    /// If the lengths differ.
    pub fn apply_own(&mut self, grad: &[f32]) {
        assert_eq!(grad.len(), self.params.len(), "optimizer: slice gradient length");
        match self.coeffs {
            Coeffs::Rmsprop { lr, alpha, eps } => {
                for ((p, &g), v) in self.params.iter_mut().zip(grad).zip(self.v.iter_mut()) {
                    *v = alpha * *v + (1.0 - alpha) * g * g;
                    *p -= lr * g / (v.sqrt() + eps);
                }
            }
            Coeffs::Adam { step_size, bc2_sqrt, beta1, beta2, eps } => {
                let it = self.params.iter_mut().zip(grad).zip(self.v.iter_mut()).zip(self.m.iter_mut());
                for (((p, &g), v), m) in it {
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

    /// Slices of any size, applied in any order, give exactly one whole step.
    #[test]
    fn slices_give_the_whole_step() {
        for spec in [OptimizerSpec::rmsprop(0.01), OptimizerSpec::adam(0.001)] {
            let grads: Vec<Vec<f32>> =
                (0..3).map(|s| (0..37).map(|i| ((i * 7 + s * 3) % 11) as f32 * 0.1 - 0.5).collect()).collect();
            let mut whole = Optimizer::new(spec, 37);
            let mut p_whole: Vec<f32> = (0..37).map(|i| i as f32 * 0.01).collect();
            let (mut sliced, mut p_sliced) = (whole.clone(), p_whole.clone());
            for g in &grads {
                whole.step(&mut p_whole, g);
                let mut slices = sliced.slices(&mut p_sliced, 8);
                assert_eq!(slices.iter().map(|s| s.range().len()).collect::<Vec<_>>(), [8, 8, 8, 8, 5]);
                for s in slices.iter_mut().rev() {
                    s.apply(g);
                }
            }
            assert_eq!((p_whole, &whole), (p_sliced, &sliced));
        }
    }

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
