//! A multilayer perceptron on nalgebra with a hand-written backward pass.
//!
//! # Parameter layout
//! All parameters live in one contiguous `Vec<f32>` so the learner can broadcast them
//! as a single slice and an actor can load them with one copy. For layer `l` with
//! `n_in` inputs and `n_out` outputs, in order of layers:
//!
//! ```text
//! [ W_0 (n_out×n_in, column-major) | b_0 (n_out) | W_1 | b_1 | ... ]
//! ```
//!
//! Column-major means `W[o, i]` sits at `offset + o + i·n_out`, which is nalgebra's
//! native order, so each block is viewed in place with no copy.
//!
//! # Batches
//! A batch of `B` inputs is a slice of `B·n_in` floats, one sample after the other;
//! nalgebra sees it as an `n_in × B` column-major matrix. Outputs come back the same
//! way (`n_out × B`). Hidden layers use ReLU; the last layer is linear.
//!
//! # Dueling head
//! A [`Layout::with_dueling`] network (Wang et al. 2016) has one more output unit in
//! its last affine layer: `[V, A_0, …, A_{n−1}]` from the last hidden layer, and its
//! outputs are `Q_j = V + A_j − mean_k A_k`. The extra unit is one more row of the
//! last layer's `W` and `b`, so the parameters stay one flat buffer of the same
//! shape rules (broadcast and checkpoints need nothing else); the fingerprint tells a
//! dueling layout from a plain one of the same sizes.
//!
//! The large products go through nalgebra's `gemm`, which hands dynamic `f32`
//! matrices to `matrixmultiply::sgemm` (strided, so transposes are free views).

use nalgebra::storage::{RawStorage, RawStorageMut};
use nalgebra::{DMatrixView, DMatrixViewMut, DVectorView, Dyn, Matrix};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Errors when parameters are loaded into a network.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MlpError {
    /// The parameter slice does not have the layout's length.
    #[error("parameter slice has {got} floats, the layout {layout} needs {expected}")]
    WrongLength {
        /// Floats supplied.
        got: usize,
        /// Floats the layout needs.
        expected: usize,
        /// The layout, as `16-200-2`.
        layout: String,
    },
    /// A layout with fewer than two sizes or a zero width.
    #[error("invalid layout {0:?}: need at least input and output sizes, all > 0")]
    InvalidLayout(Vec<usize>),
    /// A layout whose parameter count no address space holds (it overflows `usize` bytes).
    #[error("invalid layout {0:?}: its parameter count overflows the address space")]
    TooLarge(Vec<usize>),
}

/// Layer sizes from input to output, e.g. `[16, 200, 200, 200, 200, 200, 2]`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Layout {
    sizes: Vec<usize>,
    /// Dueling head: the last affine layer has `output + 1` units (V, then A).
    #[serde(default)]
    dueling: bool,
}

/// Where one layer's parameters sit in the flat buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LayerSpan {
    /// Inputs to the layer.
    pub n_in: usize,
    /// Outputs of the layer.
    pub n_out: usize,
    /// Offset of `W` (column-major, `n_out × n_in`).
    pub w: usize,
    /// Offset of `b` (`n_out`).
    pub b: usize,
}

impl Layout {
    /// A layout from input size, hidden widths and output size.
    pub fn new(input: usize, hidden: &[usize], output: usize) -> Result<Self, MlpError> {
        let mut sizes = Vec::with_capacity(hidden.len() + 2);
        sizes.push(input);
        sizes.extend_from_slice(hidden);
        sizes.push(output);
        Self::from_sizes(sizes)
    }

    /// A layout from all sizes, input first.
    pub fn from_sizes(sizes: Vec<usize>) -> Result<Self, MlpError> {
        if sizes.len() < 2 || sizes.contains(&0) {
            return Err(MlpError::InvalidLayout(sizes));
        }
        Self { sizes, dueling: false }.checked()
    }

    /// The same sizes with a dueling head (`true`) or a plain linear one.
    pub fn with_dueling(mut self, dueling: bool) -> Result<Self, MlpError> {
        self.dueling = dueling;
        self.checked()
    }

    /// Whether the network has a dueling head.
    pub fn is_dueling(&self) -> bool {
        self.dueling
    }

    /// Every count derived from the widths (parameters, their bytes) must be
    /// computable without overflow: `num_params` and friends use plain arithmetic.
    fn checked(self) -> Result<Self, MlpError> {
        let params = (0..self.num_layers())
            .try_fold(0usize, |n, l| n.checked_add(self.width(l).checked_add(1)?.checked_mul(self.width(l + 1))?));
        if params.and_then(|p| p.checked_mul(std::mem::size_of::<f32>())).is_none_or(|b| b > isize::MAX as usize) {
            return Err(MlpError::TooLarge(self.sizes));
        }
        Ok(self)
    }

    /// Units of activation `k` (0 the input): the sizes, except that a dueling head's
    /// last affine layer has one more unit than the network has outputs.
    fn width(&self, k: usize) -> usize {
        let last = self.sizes.len() - 1;
        // Saturating: `checked` calls this before it knows the widths fit.
        self.sizes[k].saturating_add(usize::from(self.dueling && k == last))
    }

    /// All sizes, input first.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// Input width.
    pub fn input(&self) -> usize {
        self.sizes[0]
    }

    /// Output width.
    pub fn output(&self) -> usize {
        self.sizes[self.sizes.len() - 1]
    }

    /// Number of affine layers.
    pub fn num_layers(&self) -> usize {
        self.sizes.len() - 1
    }

    /// Widest layer (input included), for scratch buffers.
    pub fn max_width(&self) -> usize {
        (0..self.sizes.len()).map(|k| self.width(k)).max().unwrap_or(0)
    }

    /// Where layer `l`'s weights and biases are.
    pub fn span(&self, l: usize) -> LayerSpan {
        let mut off = 0;
        for k in 0..l {
            off += (self.width(k) + 1) * self.width(k + 1);
        }
        let (n_in, n_out) = (self.width(l), self.width(l + 1));
        LayerSpan { n_in, n_out, w: off, b: off + n_in * n_out }
    }

    /// Total number of parameters.
    pub fn num_params(&self) -> usize {
        (0..self.num_layers()).map(|l| (self.width(l) + 1) * self.width(l + 1)).sum()
    }

    /// A stable 64-bit fingerprint of the sizes and the head (FNV-1a), sent with
    /// weights and stored in checkpoints so mismatched layouts are refused. A plain
    /// layout's is that of its sizes alone (as before dueling heads existed).
    pub fn fingerprint(&self) -> u64 {
        let marker = self.dueling.then_some(u64::MAX as usize);
        let bytes: Vec<u8> = self.sizes.iter().chain(&marker).flat_map(|&s| (s as u64).to_le_bytes()).collect();
        crate::hash::fnv1a(&bytes)
    }
}

impl std::fmt::Display for Layout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let parts: Vec<String> = self.sizes.iter().map(|s| s.to_string()).collect();
        f.write_str(&parts.join("-"))?;
        if self.dueling {
            f.write_str(" (dueling)")?;
        }
        Ok(())
    }
}

/// Activations kept from a forward pass for the backward pass, plus scratch space.
/// One per network and thread; reused across calls so the hot path does not allocate.
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    batch: usize,
    /// `acts[0]` is the input, `acts[l]` the output of layer `l-1` (after ReLU for hidden layers).
    acts: Vec<Vec<f32>>,
    delta: Vec<f32>,
    delta_prev: Vec<f32>,
    /// A dueling head's Q-values (`acts` last holds its V and A); empty otherwise.
    q: Vec<f32>,
}

impl Workspace {
    fn prepare(&mut self, layout: &Layout, batch: usize) {
        let widths = (0..layout.sizes.len()).map(|k| layout.width(k));
        if self.batch == batch && self.acts.iter().map(Vec::len).eq(widths.clone().map(|w| w * batch)) {
            return;
        }
        self.batch = batch;
        self.acts = widths.map(|w| vec![0.0; w * batch]).collect();
        self.delta = vec![0.0; layout.max_width() * batch];
        self.delta_prev = vec![0.0; layout.max_width() * batch];
        self.q = if layout.dueling { vec![0.0; layout.output() * batch] } else { Vec::new() };
    }

    /// The last forward pass's outputs (`n_out × batch`, sample after sample).
    pub fn output(&self) -> &[f32] {
        if !self.q.is_empty() {
            return &self.q;
        }
        self.acts.last().map(Vec::as_slice).unwrap_or(&[])
    }
}

/// Batches up to this size go through nalgebra's matrix-vector code in the
/// forward pass (contiguous operands only, where it is correct and fastest).
const SMALL_BATCH: usize = 4;

/// `c ← α·a·b + β·c` on nalgebra views of any strides, through `matrixmultiply`.
///
/// nalgebra's own `gemm` does the same for matrices whose every dimension exceeds 5
/// and falls back to column-by-column `gemv` below that, which is slow for this
/// network's 2-wide output layer and 4-wide input layer (the profile in
/// docs/benchmarks.md) and, in 0.33, mis-handles a left operand with a row stride
/// above 1. Calling the kernel directly serves every shape the same way.
pub(crate) fn gemm<SA, SB, SC>(
    alpha: f32,
    a: &Matrix<f32, Dyn, Dyn, SA>,
    b: &Matrix<f32, Dyn, Dyn, SB>,
    beta: f32,
    c: &mut Matrix<f32, Dyn, Dyn, SC>,
) where
    SA: RawStorage<f32, Dyn, Dyn>,
    SB: RawStorage<f32, Dyn, Dyn>,
    SC: RawStorageMut<f32, Dyn, Dyn>,
{
    let (m, k) = a.shape();
    let (k2, n) = b.shape();
    assert!(k == k2 && c.shape() == (m, n), "gemm: shapes {m}x{k} · {k2}x{n} → {:?}", c.shape());
    if m == 0 || n == 0 {
        return;
    }
    let (rsa, csa) = a.strides();
    let (rsb, csb) = b.strides();
    let (rsc, csc) = c.strides();
    // SAFETY: each view was built from a slice that nalgebra checked covers every
    // element its shape and strides address, so all reads of a and b and all writes
    // of c stay in bounds; c is borrowed mutably, so it cannot alias a or b.
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            alpha,
            a.as_ptr(),
            rsa as isize,
            csa as isize,
            b.as_ptr(),
            rsb as isize,
            csb as isize,
            beta,
            c.as_mut_ptr(),
            rsc as isize,
            csc as isize,
        );
    }
}

/// A ReLU MLP whose parameters are one flat `f32` buffer (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    layout: Layout,
    params: Vec<f32>,
}

impl Mlp {
    /// A network initialised like PyTorch's `nn.Linear`: weights and biases uniform
    /// in `±1/√fan_in`.
    pub fn new<R: Rng + ?Sized>(layout: Layout, rng: &mut R) -> Self {
        let mut params = vec![0.0; layout.num_params()];
        for l in 0..layout.num_layers() {
            let s = layout.span(l);
            let bound = 1.0 / (s.n_in as f32).sqrt();
            for p in &mut params[s.w..s.b + s.n_out] {
                *p = rng.random_range(-bound..bound);
            }
        }
        Self { layout, params }
    }

    /// A network with the given parameters.
    pub fn from_params(layout: Layout, params: Vec<f32>) -> Result<Self, MlpError> {
        let mut net = Self { params: vec![0.0; layout.num_params()], layout };
        net.load(&params)?;
        Ok(net)
    }

    /// The layout.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// All parameters, in the documented layout.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// All parameters, mutable (the optimizer's view).
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// Copies `src` into the parameters: one `memcpy`.
    pub fn load(&mut self, src: &[f32]) -> Result<(), MlpError> {
        if src.len() != self.params.len() {
            return Err(MlpError::WrongLength {
                got: src.len(),
                expected: self.params.len(),
                layout: self.layout.to_string(),
            });
        }
        self.params.copy_from_slice(src);
        Ok(())
    }

    /// Forward pass for `batch` inputs laid out sample after sample; returns the
    /// outputs (`n_out` per sample) and keeps activations in `ws` for [`Mlp::backward`].
    ///
    /// # Panics
    /// If `input.len() != batch · n_in`.
    pub fn forward<'w>(&self, input: &[f32], batch: usize, ws: &'w mut Workspace) -> &'w [f32] {
        self.view().forward(input, batch, ws)
    }

    /// The network as a view: its layout and a borrow of its parameters.
    pub fn view(&self) -> MlpView<'_> {
        MlpView { layout: &self.layout, params: &self.params }
    }

    /// The layout and the parameters, taken apart.
    pub fn into_parts(self) -> (Layout, Vec<f32>) {
        (self.layout, self.params)
    }

    /// Backward pass for the last [`Mlp::forward`] on `ws`: given `d_out`
    /// (∂loss/∂output, `n_out × batch`), writes ∂loss/∂params into `grad`
    /// (same layout as the parameters, overwritten, not accumulated).
    ///
    /// # Panics
    /// If the lengths do not match the last forward pass.
    pub fn backward(&self, ws: &mut Workspace, d_out: &[f32], grad: &mut [f32]) {
        let batch = ws.batch;
        assert_eq!(d_out.len(), batch * self.layout.output(), "backward: d_out length");
        assert_eq!(grad.len(), self.params.len(), "backward: grad length");
        if self.layout.dueling {
            // Through the aggregation: ∂/∂V = Σ_j ∂/∂Q_j, ∂/∂A_k = ∂/∂Q_k − mean_j ∂/∂Q_j.
            let na = self.layout.output();
            for (raw, dq) in ws.delta.chunks_exact_mut(na + 1).zip(d_out.chunks_exact(na)) {
                let sum: f32 = dq.iter().sum();
                raw[0] = sum;
                for (r, g) in raw[1..].iter_mut().zip(dq) {
                    *r = g - sum / na as f32;
                }
            }
        } else {
            ws.delta[..d_out.len()].copy_from_slice(d_out);
        }
        for l in (0..self.layout.num_layers()).rev() {
            let s = self.layout.span(l);
            let dz = DMatrixView::from_slice(&ws.delta[..s.n_out * batch], s.n_out, batch);
            // x^T as a strided view of the column-major input: (batch × n_in).
            let xt = DMatrixView::from_slice_with_strides(&ws.acts[l], batch, s.n_in, s.n_in, 1);
            let (gw, gb) = grad[s.w..s.b + s.n_out].split_at_mut(s.n_in * s.n_out);
            gemm(1.0, &dz, &xt, 0.0, &mut DMatrixViewMut::from_slice(gw, s.n_out, s.n_in));
            // db = row sums of dz, accumulated column by column (contiguous reads).
            gb.fill(0.0);
            for col in ws.delta[..s.n_out * batch].chunks_exact(s.n_out) {
                for (g, v) in gb.iter_mut().zip(col) {
                    *g += v;
                }
            }
            if l == 0 {
                break;
            }
            // dx = W^T dz, then through the ReLU of the previous layer (acts[l] > 0).
            let wt = DMatrixView::from_slice_with_strides(&self.params[s.w..s.b], s.n_in, s.n_out, s.n_out, 1);
            let mut dx = DMatrixViewMut::from_slice(&mut ws.delta_prev[..s.n_in * batch], s.n_in, batch);
            gemm(1.0, &wt, &dz, 0.0, &mut dx);
            for (d, &a) in ws.delta_prev[..s.n_in * batch].iter_mut().zip(&ws.acts[l]) {
                if a <= 0.0 {
                    *d = 0.0;
                }
            }
            std::mem::swap(&mut ws.delta, &mut ws.delta_prev);
        }
    }

    /// Greedy action for one input: the index of the largest output (first on ties).
    pub fn argmax(&self, input: &[f32], ws: &mut Workspace) -> usize {
        argmax(self.forward(input, 1, ws))
    }
}

/// A network whose parameters are borrowed from elsewhere (an actor runs its policy on
/// the weights sample in shared memory, in place): the forward pass of [`Mlp`].
#[derive(Debug, Clone, Copy)]
pub struct MlpView<'a> {
    layout: &'a Layout,
    params: &'a [f32],
}

impl<'a> MlpView<'a> {
    /// A view of `params` as a network of `layout`.
    pub fn new(layout: &'a Layout, params: &'a [f32]) -> Result<Self, MlpError> {
        if params.len() != layout.num_params() {
            return Err(MlpError::WrongLength {
                got: params.len(),
                expected: layout.num_params(),
                layout: layout.to_string(),
            });
        }
        Ok(Self { layout, params })
    }

    /// The layout.
    pub fn layout(&self) -> &'a Layout {
        self.layout
    }

    /// The parameters.
    pub fn params(&self) -> &'a [f32] {
        self.params
    }

    /// Forward pass for `batch` inputs laid out sample after sample; returns the
    /// outputs (`n_out` per sample) and keeps activations in `ws` for [`Mlp::backward`] (which needs an owned network).
    ///
    /// # Panics
    /// If `input.len() != batch · n_in`.
    pub fn forward<'w>(&self, input: &[f32], batch: usize, ws: &'w mut Workspace) -> &'w [f32] {
        assert_eq!(input.len(), batch * self.layout.input(), "forward: input length");
        ws.prepare(self.layout, batch);
        ws.acts[0].copy_from_slice(input);
        let last = self.layout.num_layers() - 1;
        for l in 0..=last {
            let s = self.layout.span(l);
            let (before, after) = ws.acts.split_at_mut(l + 1);
            let x = DMatrixView::from_slice(&before[l], s.n_in, batch);
            let w = DMatrixView::from_slice(&self.params[s.w..s.b], s.n_out, s.n_in);
            let bias = DVectorView::from_slice(&self.params[s.b..s.b + s.n_out], s.n_out);
            let mut z = DMatrixViewMut::from_slice(&mut after[0], s.n_out, batch);
            for mut col in z.column_iter_mut() {
                col.copy_from(&bias);
            }
            if batch <= SMALL_BATCH {
                // Acting (batch 1): nalgebra's gemv path beats packing for matrixmultiply.
                z.gemm(1.0, &w, &x, 1.0);
            } else {
                gemm(1.0, &w, &x, 1.0, &mut z);
            }
            if l < last {
                z.apply(|v| *v = v.max(0.0));
            }
        }
        if self.layout.dueling {
            // Q_j = V + A_j − mean(A), per sample.
            let na = self.layout.output();
            let raw = &ws.acts[last + 1];
            for (q, va) in ws.q.chunks_exact_mut(na).zip(raw.chunks_exact(na + 1)) {
                let mean_a = va[1..].iter().sum::<f32>() / na as f32;
                for (qj, aj) in q.iter_mut().zip(&va[1..]) {
                    *qj = va[0] + aj - mean_a;
                }
            }
        }
        ws.output()
    }

    /// Greedy action for one input: the index of the largest output (first on ties).
    pub fn argmax(&self, input: &[f32], ws: &mut Workspace) -> usize {
        argmax(self.forward(input, 1, ws))
    }
}

/// Index of the largest value (first on ties); 0 for an empty slice.
pub fn argmax(values: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in values.iter().enumerate() {
        if v > values[best] {
            best = i;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{rngs::StdRng, SeedableRng};

    fn small() -> Mlp {
        Mlp::new(Layout::new(3, &[7, 6], 2).unwrap(), &mut StdRng::seed_from_u64(1))
    }

    #[test]
    fn layout_offsets_and_count() {
        let l = Layout::new(16, &[200, 200, 200, 200, 200], 2).unwrap();
        assert_eq!(l.num_params(), 16 * 200 + 200 + 4 * (200 * 200 + 200) + 200 * 2 + 2);
        assert_eq!(l.num_params(), 164_602);
        let s1 = l.span(1);
        assert_eq!((s1.w, s1.b, s1.n_in, s1.n_out), (3400, 3400 + 40_000, 200, 200));
        assert_eq!(l.to_string(), "16-200-200-200-200-200-2");
        assert_ne!(l.fingerprint(), Layout::new(16, &[200, 200, 200, 200], 2).unwrap().fingerprint());
        assert!(Layout::new(4, &[0], 2).is_err());
    }

    #[test]
    fn forward_matches_naive_computation() {
        let net = small();
        let mut rng = StdRng::seed_from_u64(2);
        let batch = 9;
        let x: Vec<f32> = (0..3 * batch).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut ws = Workspace::default();
        let out = net.forward(&x, batch, &mut ws).to_vec();
        for b in 0..batch {
            let mut a: Vec<f32> = x[b * 3..b * 3 + 3].to_vec();
            for l in 0..3 {
                let s = net.layout().span(l);
                let mut z = vec![0.0f32; s.n_out];
                for (o, zo) in z.iter_mut().enumerate() {
                    *zo = net.params()[s.b + o];
                    for (i, ai) in a.iter().enumerate() {
                        *zo += net.params()[s.w + o + i * s.n_out] * ai;
                    }
                    if l < 2 {
                        *zo = zo.max(0.0);
                    }
                }
                a = z;
            }
            for o in 0..2 {
                assert!((a[o] - out[b * 2 + o]).abs() < 1e-5, "sample {b} out {o}");
            }
            // Batch-1 forward agrees with the batched one.
            let one = net.forward(&x[b * 3..b * 3 + 3], 1, &mut Workspace::default()).to_vec();
            assert!((one[0] - out[b * 2]).abs() < 1e-5 && (one[1] - out[b * 2 + 1]).abs() < 1e-5);
        }
    }

    /// Loss = Σ c ⊙ output for a fixed random c, so ∂loss/∂output = c.
    #[test]
    fn gradients_match_finite_differences() {
        // Widths above 5 so nalgebra takes the matrixmultiply path, as in training.
        let mut net = Mlp::new(Layout::new(6, &[8, 7], 3).unwrap(), &mut StdRng::seed_from_u64(5));
        for batch in [11, 3] {
            check_gradients(&mut net, batch);
        }
    }

    fn check_gradients(net: &mut Mlp, batch: usize) {
        let mut rng = StdRng::seed_from_u64(6);
        let x: Vec<f32> = (0..6 * batch).map(|_| rng.random_range(-1.0..1.0)).collect();
        let c: Vec<f32> = (0..3 * batch).map(|_| rng.random_range(-1.0..1.0)).collect();
        let loss = |net: &Mlp| -> f64 {
            let mut ws = Workspace::default();
            let out = net.forward(&x, batch, &mut ws);
            out.iter().zip(&c).map(|(o, c)| f64::from(*o) * f64::from(*c)).sum()
        };
        let mut ws = Workspace::default();
        net.forward(&x, batch, &mut ws);
        let mut grad = vec![0.0; net.params().len()];
        net.backward(&mut ws, &c, &mut grad);
        let h = 1e-3f32;
        let mut checked = 0;
        for (i, &g) in grad.iter().enumerate() {
            let orig = net.params()[i];
            net.params_mut()[i] = orig + h;
            let up = loss(net);
            net.params_mut()[i] = orig - h;
            let down = loss(net);
            net.params_mut()[i] = orig;
            let numeric = (up - down) / (2.0 * f64::from(h));
            let analytic = f64::from(g);
            // ReLU kinks make a few central differences wrong; they are rare with these
            // inputs, and a systematic error would fail nearly every parameter.
            if (numeric - analytic).abs() <= 1e-3 * (1.0 + numeric.abs()) {
                checked += 1;
            }
        }
        assert!(checked as f64 >= 0.99 * net.params().len() as f64, "{checked}/{}", net.params().len());
    }

    /// The dueling head: one more unit in the last layer, Q = V + A − mean(A) (by
    /// hand from the raw outputs), gradients by finite differences, a fingerprint and
    /// parameter count of its own.
    #[test]
    fn dueling_head_aggregates_and_its_gradient_matches_finite_differences() {
        let plain = Layout::new(6, &[8, 7], 3).unwrap();
        let layout = plain.clone().with_dueling(true).unwrap();
        assert!(layout.is_dueling() && !plain.is_dueling());
        assert_eq!(layout.num_params(), plain.num_params() + 7 + 1);
        assert_eq!(layout.span(2).n_out, 4);
        assert_eq!(layout.output(), 3);
        assert_ne!(layout.fingerprint(), plain.fingerprint());
        assert_eq!(plain.clone().with_dueling(false).unwrap().fingerprint(), plain.fingerprint());
        assert_eq!(layout.to_string(), "6-8-7-3 (dueling)");
        let mut net = Mlp::new(layout, &mut StdRng::seed_from_u64(5));
        let x: Vec<f32> = (0..12).map(|k| (k as f32 * 0.37).sin()).collect();
        let mut ws = Workspace::default();
        let q = net.forward(&x, 2, &mut ws).to_vec();
        assert_eq!(q.len(), 6);
        for b in 0..2 {
            let raw = &ws.acts[3][b * 4..(b + 1) * 4];
            let mean_a = (raw[1] + raw[2] + raw[3]) / 3.0;
            for j in 0..3 {
                assert!((q[b * 3 + j] - (raw[0] + raw[1 + j] - mean_a)).abs() < 1e-6);
            }
            // The advantages enter with mean zero: mean_j Q_j = V.
            assert!(((q[b * 3] + q[b * 3 + 1] + q[b * 3 + 2]) / 3.0 - raw[0]).abs() < 1e-5);
        }
        // A batch-1 forward (the acting path) agrees with the batched one.
        let one = net.forward(&x[6..], 1, &mut Workspace::default()).to_vec();
        assert!(one.iter().zip(&q[3..]).all(|(a, b)| (a - b).abs() < 1e-5));
        for batch in [11, 3] {
            check_gradients(&mut net, batch);
        }
    }

    #[test]
    fn load_checks_length() {
        let mut net = small();
        let err = net.load(&[0.0; 3]).unwrap_err();
        assert!(err.to_string().contains("3-7-6-2"), "{err}");
        let other = small();
        net.params_mut()[0] = 42.0;
        net.load(other.params()).unwrap();
        assert_eq!(net, other);
    }

    #[test]
    fn argmax_takes_first_of_ties() {
        assert_eq!(argmax(&[1.0, 3.0, 3.0]), 1);
        assert_eq!(argmax(&[0.5, -1.0]), 0);
    }
}
