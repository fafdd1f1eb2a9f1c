//! A 2-D convolution layer on nalgebra's matrix product (im2col), with a hand-written
//! backward pass: the building block of the convolutional Q-networks (issue 35; not yet
//! part of [`crate::mlp`]'s layouts).
//!
//! # Layout
//! Images are **channels last** (`H × W × C`, as Gymnasium gives them and as they cross
//! shared memory), one sample after the other. That order is kept inside: a patch's
//! rows `dy` are runs of `kernel · C` contiguous values of the input, so im2col copies
//! whole runs, and the product's output, `out_c × positions` column-major, *is* the
//! next layer's `H' × W' × out_c` image, with no transpose between layers.
//!
//! Parameters are one flat `f32` block, as the MLP's: `W` (`out_c × patch`,
//! column-major, `patch = kernel · kernel · C` in `(dy, dx, c)` order) then `b`
//! (`out_c`). A 1 × 1 kernel is thus exactly a dense layer of the MLP's layout, applied
//! at every position (a test checks it).
//!
//! # The product
//! For a batch of `B` images, `cols` is `patch × (B · positions)`: column `j` is the
//! patch under output position `j`. Then `out = W · cols + b` (one `gemm`), and back:
//! `dW = dZ · colsᵀ`, `db` the row sums of `dZ`, `dcols = Wᵀ · dZ`, scattered back
//! into the input's gradient (col2im). Valid padding only (no padding), any stride.

use nalgebra::{DMatrixView, DMatrixViewMut};

use crate::mlp::gemm;

/// A convolution that cannot be built, naming what is wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConvError {
    /// A size of 0.
    #[error("conv {what} is 0, expected at least 1")]
    Zero {
        /// Which size.
        what: &'static str,
    },
    /// A kernel larger than the image it slides over.
    #[error("conv kernel {kernel}x{kernel} is larger than its {h}x{w} input")]
    KernelTooLarge {
        /// The kernel's side.
        kernel: usize,
        /// The input's height.
        h: usize,
        /// The input's width.
        w: usize,
    },
}

/// One convolution: a `kernel × kernel` window moved by `stride` over an
/// `in_h × in_w × in_c` image, `out_c` filters, valid padding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Conv2d {
    in_h: usize,
    in_w: usize,
    in_c: usize,
    out_c: usize,
    kernel: usize,
    stride: usize,
}

/// Scratch of a convolution's forward and backward passes, reused across calls so the
/// training step does not allocate once it has the batch's size.
#[derive(Debug, Clone, Default)]
pub struct ConvWorkspace {
    /// The last forward pass's patches (`patch × columns`).
    cols: Vec<f32>,
    /// The patches' gradient.
    d_cols: Vec<f32>,
    /// The batch the patches are of.
    batch: usize,
}

impl Conv2d {
    /// A convolution of `out_c` filters of `kernel × kernel` moved by `stride` over an
    /// `[h, w, c]` image; refused for a size of 0 or a kernel larger than the image.
    pub fn new([h, w, c]: [usize; 3], out_c: usize, kernel: usize, stride: usize) -> Result<Self, ConvError> {
        for (what, v) in [("input height", h), ("input width", w), ("input channels", c)] {
            if v == 0 {
                return Err(ConvError::Zero { what });
            }
        }
        for (what, v) in [("filters", out_c), ("kernel", kernel), ("stride", stride)] {
            if v == 0 {
                return Err(ConvError::Zero { what });
            }
        }
        if kernel > h || kernel > w {
            return Err(ConvError::KernelTooLarge { kernel, h, w });
        }
        Ok(Self { in_h: h, in_w: w, in_c: c, out_c, kernel, stride })
    }

    /// The output image's `[h, w, c]`.
    pub const fn output_shape(&self) -> [usize; 3] {
        [(self.in_h - self.kernel) / self.stride + 1, (self.in_w - self.kernel) / self.stride + 1, self.out_c]
    }

    /// Output positions of one image.
    const fn positions(&self) -> usize {
        let [h, w, _] = self.output_shape();
        h * w
    }

    /// Values in one patch (one column of `cols`, one row of `W`).
    pub const fn patch(&self) -> usize {
        self.kernel * self.kernel * self.in_c
    }

    /// Values of one input image.
    pub const fn input_len(&self) -> usize {
        self.in_h * self.in_w * self.in_c
    }

    /// Values of one output image.
    pub const fn output_len(&self) -> usize {
        self.positions() * self.out_c
    }

    /// Parameters: `W` then `b`.
    pub const fn num_params(&self) -> usize {
        self.out_c * self.patch() + self.out_c
    }

    /// Multiply-adds of one image's forward pass.
    pub const fn macs(&self) -> usize {
        self.positions() * self.out_c * self.patch()
    }

    /// Where the patch row `dy` of output position `(oy, ox)` starts in one image.
    const fn row_start(&self, oy: usize, ox: usize, dy: usize) -> usize {
        ((oy * self.stride + dy) * self.in_w + ox * self.stride) * self.in_c
    }

    /// Fills `ws.cols` with the patches of `batch` images (im2col).
    fn im2col(&self, input: &[f32], batch: usize, ws: &mut ConvWorkspace) {
        let (patch, run) = (self.patch(), self.kernel * self.in_c);
        let [oh, ow, _] = self.output_shape();
        ws.cols.resize(patch * batch * oh * ow, 0.0);
        ws.batch = batch;
        let mut columns = ws.cols.chunks_exact_mut(patch);
        for image in input.chunks_exact(self.input_len()) {
            for oy in 0..oh {
                for ox in 0..ow {
                    let col = columns.next().expect("cols sized for every position");
                    for (dy, dst) in col.chunks_exact_mut(run).enumerate() {
                        let start = self.row_start(oy, ox, dy);
                        dst.copy_from_slice(&image[start..start + run]);
                    }
                }
            }
        }
    }

    /// `out ← W · patches(input) + b` for `batch` images (`batch · output_len()` values,
    /// channels last), then ReLU if `relu`; keeps the patches in `ws` for
    /// [`Self::backward`].
    ///
    /// # Panics
    /// If `params`, `input` or `out` is not of this convolution's size.
    pub fn forward(
        &self,
        params: &[f32],
        input: &[f32],
        batch: usize,
        relu: bool,
        ws: &mut ConvWorkspace,
        out: &mut [f32],
    ) {
        assert_eq!(params.len(), self.num_params(), "conv forward: params length");
        assert_eq!(input.len(), batch * self.input_len(), "conv forward: input length");
        assert_eq!(out.len(), batch * self.output_len(), "conv forward: output length");
        self.im2col(input, batch, ws);
        let (patch, n) = (self.patch(), batch * self.positions());
        let (w, b) = params.split_at(self.out_c * patch);
        let w = DMatrixView::from_slice(w, self.out_c, patch);
        let cols = DMatrixView::from_slice(&ws.cols, patch, n);
        gemm(1.0, &w, &cols, 0.0, &mut DMatrixViewMut::from_slice(out, self.out_c, n));
        for column in out.chunks_exact_mut(self.out_c) {
            for (v, bias) in column.iter_mut().zip(b) {
                *v += bias;
                if relu && *v < 0.0 {
                    *v = 0.0;
                }
            }
        }
    }

    /// From `d_out`, the loss's gradient with respect to the last [`Self::forward`]'s
    /// outputs before any ReLU (`batch · output_len()` values): the parameters'
    /// gradient into `grad` (overwritten) and, if asked, the input's into `d_input`
    /// (overwritten).
    ///
    /// # Panics
    /// If the lengths are not of this convolution and the last forward pass.
    pub fn backward(
        &self,
        params: &[f32],
        d_out: &[f32],
        ws: &mut ConvWorkspace,
        grad: &mut [f32],
        d_input: Option<&mut [f32]>,
    ) {
        let (patch, n) = (self.patch(), ws.batch * self.positions());
        assert_eq!(d_out.len(), self.out_c * n, "conv backward: d_out length");
        assert_eq!(grad.len(), self.num_params(), "conv backward: grad length");
        let dz = DMatrixView::from_slice(d_out, self.out_c, n);
        let (gw, gb) = grad.split_at_mut(self.out_c * patch);
        // colsᵀ as a strided view of the column-major patches: (n × patch).
        let cols_t = DMatrixView::from_slice_with_strides(&ws.cols, n, patch, patch, 1);
        gemm(1.0, &dz, &cols_t, 0.0, &mut DMatrixViewMut::from_slice(gw, self.out_c, patch));
        gb.fill(0.0);
        for column in d_out.chunks_exact(self.out_c) {
            for (g, v) in gb.iter_mut().zip(column) {
                *g += v;
            }
        }
        let Some(d_input) = d_input else { return };
        assert_eq!(d_input.len(), ws.batch * self.input_len(), "conv backward: d_input length");
        ws.d_cols.resize(patch * n, 0.0);
        let w_t = DMatrixView::from_slice_with_strides(&params[..self.out_c * patch], patch, self.out_c, self.out_c, 1);
        gemm(1.0, &w_t, &dz, 0.0, &mut DMatrixViewMut::from_slice(&mut ws.d_cols, patch, n));
        self.col2im(&ws.d_cols, d_input);
    }

    /// Adds every patch's gradient back onto the input positions it was copied from.
    fn col2im(&self, d_cols: &[f32], d_input: &mut [f32]) {
        let run = self.kernel * self.in_c;
        let [oh, ow, _] = self.output_shape();
        d_input.fill(0.0);
        let mut columns = d_cols.chunks_exact(self.patch());
        for image in d_input.chunks_exact_mut(self.input_len()) {
            for oy in 0..oh {
                for ox in 0..ow {
                    let col = columns.next().expect("d_cols holds every position");
                    for (dy, src) in col.chunks_exact(run).enumerate() {
                        let start = self.row_start(oy, ox, dy);
                        for (d, s) in image[start..start + run].iter_mut().zip(src) {
                            *d += s;
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mlp::{Layout, Mlp, Workspace};
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    fn random(n: usize, rng: &mut StdRng) -> Vec<f32> {
        (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
    }

    /// The convolution by its definition, one output value at a time, in f64.
    fn naive(c: &Conv2d, params: &[f32], input: &[f32], batch: usize) -> Vec<f64> {
        let [oh, ow, oc] = c.output_shape();
        let mut out = Vec::new();
        for b in 0..batch {
            for oy in 0..oh {
                for ox in 0..ow {
                    for o in 0..oc {
                        let mut z = f64::from(params[oc * c.patch() + o]);
                        for dy in 0..c.kernel {
                            for dx in 0..c.kernel {
                                for ci in 0..c.in_c {
                                    let (y, x) = (oy * c.stride + dy, ox * c.stride + dx);
                                    let v = input[b * c.input_len() + (y * c.in_w + x) * c.in_c + ci];
                                    let p = (dy * c.kernel + dx) * c.in_c + ci;
                                    z += f64::from(params[o + p * oc]) * f64::from(v);
                                }
                            }
                        }
                        out.push(z);
                    }
                }
            }
        }
        out
    }

    /// The MinAtar and Nature DQN shapes, strides 1, 2 and 4, batches 1 and 5: the
    /// product gives the definition's outputs.
    #[test]
    fn forward_matches_the_definition_at_every_stride() {
        let mut rng = StdRng::seed_from_u64(1);
        for (shape, out_c, k, s) in [
            ([10, 10, 4], 16, 3, 1),
            ([84, 84, 4], 32, 8, 4),
            ([20, 20, 32], 64, 4, 2),
            ([9, 9, 64], 64, 3, 1),
            ([7, 5, 3], 2, 2, 2),
        ] {
            let c = Conv2d::new(shape, out_c, k, s).unwrap();
            for batch in [1, 5] {
                let params = random(c.num_params(), &mut rng);
                let input = random(batch * c.input_len(), &mut rng);
                let mut out = vec![0.0; batch * c.output_len()];
                c.forward(&params, &input, batch, false, &mut ConvWorkspace::default(), &mut out);
                for (i, (got, want)) in out.iter().zip(naive(&c, &params, &input, batch)).enumerate() {
                    assert!((f64::from(*got) - want).abs() <= 1e-4 * (1.0 + want.abs()), "{shape:?} k{k} s{s} [{i}]");
                }
            }
        }
        assert_eq!(Conv2d::new([84, 84, 4], 32, 8, 4).unwrap().output_shape(), [20, 20, 32]);
        assert_eq!(Conv2d::new([10, 10, 4], 16, 3, 1).unwrap().output_len(), 1_024);
    }

    /// A 1 × 1 kernel is the MLP's dense layer (same parameter layout) at every position.
    #[test]
    fn a_one_by_one_kernel_is_a_dense_layer() {
        let mut rng = StdRng::seed_from_u64(2);
        let c = Conv2d::new([3, 4, 6], 5, 1, 1).unwrap();
        let params = random(c.num_params(), &mut rng);
        let input = random(2 * c.input_len(), &mut rng);
        let mut out = vec![0.0; 2 * c.output_len()];
        c.forward(&params, &input, 2, false, &mut ConvWorkspace::default(), &mut out);
        let dense = Mlp::from_params(Layout::new(6, &[], 5).unwrap(), params).unwrap();
        let mut ws = Workspace::default();
        let want = dense.forward(&input, 2 * 3 * 4, &mut ws);
        for (a, b) in out.iter().zip(want) {
            assert!((a - b).abs() <= 1e-5 * (1.0 + b.abs()), "{a} vs {b}");
        }
    }

    /// The parameters' and the input's gradients against central differences of a
    /// linear loss (Σ out · c, no ReLU: no kinks), at strides 1 and 2.
    #[test]
    fn gradients_match_finite_differences() {
        let mut rng = StdRng::seed_from_u64(3);
        for (shape, out_c, k, s, batch) in [([6, 5, 3], 4, 3, 1, 2), ([7, 7, 2], 3, 3, 2, 3)] {
            let c = Conv2d::new(shape, out_c, k, s).unwrap();
            let mut params = random(c.num_params(), &mut rng);
            let mut input = random(batch * c.input_len(), &mut rng);
            let weights = random(batch * c.output_len(), &mut rng);
            let loss = |params: &[f32], input: &[f32]| -> f64 {
                naive(&c, params, input, batch).iter().zip(&weights).map(|(o, w)| o * f64::from(*w)).sum()
            };
            let mut ws = ConvWorkspace::default();
            let mut out = vec![0.0; batch * c.output_len()];
            c.forward(&params, &input, batch, false, &mut ws, &mut out);
            let (mut grad, mut d_input) = (vec![0.0; c.num_params()], vec![0.0; input.len()]);
            c.backward(&params, &weights, &mut ws, &mut grad, Some(&mut d_input));
            let h = 1e-2f32;
            let numeric = |v: &mut [f32], i: usize, f: &dyn Fn(&[f32]) -> f64| {
                let orig = v[i];
                v[i] = orig + h;
                let up = f(v);
                v[i] = orig - h;
                let down = f(v);
                v[i] = orig;
                (up - down) / (2.0 * f64::from(h))
            };
            let (input_now, params_now) = (input.clone(), params.clone());
            for (i, g) in grad.iter().enumerate() {
                let (n, g) = (numeric(&mut params, i, &|p| loss(p, &input_now)), f64::from(*g));
                assert!((n - g).abs() <= 1e-3 * (1.0 + n.abs()), "{shape:?} param {i}: {n} vs {g}");
            }
            for (i, g) in d_input.iter().enumerate() {
                let (n, g) = (numeric(&mut input, i, &|x| loss(&params_now, x)), f64::from(*g));
                assert!((n - g).abs() <= 1e-3 * (1.0 + n.abs()), "{shape:?} input {i}: {n} vs {g}");
            }
        }
    }

    /// ReLU clips the outputs at 0 and nothing else.
    #[test]
    fn relu_clips_negative_outputs() {
        let mut rng = StdRng::seed_from_u64(4);
        let c = Conv2d::new([5, 5, 2], 3, 2, 1).unwrap();
        let params = random(c.num_params(), &mut rng);
        let input = random(c.input_len(), &mut rng);
        let (mut lin, mut relu) = (vec![0.0; c.output_len()], vec![0.0; c.output_len()]);
        let mut ws = ConvWorkspace::default();
        c.forward(&params, &input, 1, false, &mut ws, &mut lin);
        c.forward(&params, &input, 1, true, &mut ws, &mut relu);
        assert!(lin.iter().any(|v| *v < 0.0));
        assert!(lin.iter().zip(&relu).all(|(l, r)| *r == l.max(0.0)));
    }

    /// Sizes of 0 and a kernel past the image are refused, naming them.
    #[test]
    fn impossible_convolutions_are_refused_by_name() {
        assert_eq!(Conv2d::new([10, 10, 4], 16, 0, 1), Err(ConvError::Zero { what: "kernel" }));
        assert_eq!(Conv2d::new([10, 10, 4], 16, 3, 0), Err(ConvError::Zero { what: "stride" }));
        assert_eq!(Conv2d::new([0, 10, 4], 16, 3, 1), Err(ConvError::Zero { what: "input height" }));
        let e = Conv2d::new([10, 4, 4], 16, 5, 1).unwrap_err();
        assert_eq!(e.to_string(), "conv kernel 5x5 is larger than its 10x4 input");
    }
}
