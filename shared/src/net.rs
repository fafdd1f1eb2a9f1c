//! A Q-network's layer stack as text, the grammar of `--net` (issue 35; the layers
//! themselves are [`crate::conv`] and [`crate::mlp`], not yet joined into one network).
//!
//! ```text
//! net    := preset | layer ("," layer)*
//! preset := "minatar" | "nature"
//! layer  := "conv" FILTERS "k" KERNEL "s" STRIDE   (a 2-D convolution, valid padding, ReLU)
//!         | "fc" UNITS                             (a dense layer, ReLU)
//! ```
//!
//! Convolutions come first and read the image; the first dense layer reads their
//! output flattened (or the observation, for a vector); the output layer (one unit
//! per action, or the dueling head) follows the last layer given. `minatar` is Young
//! & Tian's (2019) DQN, `conv16k3s1,fc128`; `nature` is Mnih et al.'s (2015),
//! `conv32k8s4,conv64k4s2,conv64k3s1,fc512`. `--hidden 64,64` is `fc64,fc64`.

use std::fmt;

use crate::conv::{Conv2d, ConvError};
use crate::obs::Shape;

/// One layer of a [`NetSpec`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LayerSpec {
    /// `conv{filters}k{kernel}s{stride}`.
    Conv {
        /// Output channels.
        filters: usize,
        /// Side of the square kernel.
        kernel: usize,
        /// Step of the kernel, both ways.
        stride: usize,
    },
    /// `fc{units}`.
    Dense {
        /// Output units.
        units: usize,
    },
}

impl fmt::Display for LayerSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LayerSpec::Conv { filters, kernel, stride } => write!(f, "conv{filters}k{kernel}s{stride}"),
            LayerSpec::Dense { units } => write!(f, "fc{units}"),
        }
    }
}

/// A `--net` that cannot be built, naming the layer (its place, 1-based, and text).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NetError {
    /// Text that is no layer of the grammar.
    #[error("--net layer {index} {text:?} is not a layer: expected convFkKsS (e.g. conv16k3s1), fcN (e.g. fc128), or a preset (minatar, nature)")]
    Syntax {
        /// Its place.
        index: usize,
        /// Its text.
        text: String,
    },
    /// A size of 0.
    #[error("--net layer {index} {layer}: {what} is 0, expected at least 1")]
    Zero {
        /// Its place.
        index: usize,
        /// The layer.
        layer: LayerSpec,
        /// Which size.
        what: &'static str,
    },
    /// A convolution after a dense layer.
    #[error("--net layer {index} {layer} follows a dense layer: convolutions come first")]
    ConvAfterDense {
        /// Its place.
        index: usize,
        /// The layer.
        layer: LayerSpec,
    },
    /// A convolution on a vector observation.
    #[error("--net layer {index} {layer} is a convolution, but the observation is a vector of {n}: convolutions need an image [H, W, C]")]
    ConvOnVector {
        /// Its place.
        index: usize,
        /// The layer.
        layer: LayerSpec,
        /// The vector's length.
        n: usize,
    },
    /// A kernel larger than the image it slides over.
    #[error("--net layer {index} {layer}: its {kernel}x{kernel} kernel is larger than its {h}x{w} input")]
    KernelTooLarge {
        /// Its place.
        index: usize,
        /// The layer.
        layer: LayerSpec,
        /// Kernel side.
        kernel: usize,
        /// Input height.
        h: usize,
        /// Input width.
        w: usize,
    },
}

/// A network's hidden layers, in order (see the module docs).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NetSpec {
    layers: Vec<LayerSpec>,
}

impl fmt::Display for NetSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, l) in self.layers.iter().enumerate() {
            write!(f, "{}{l}", if i == 0 { "" } else { "," })?;
        }
        Ok(())
    }
}

/// The number after `prefix` at the start of `text`, and the rest.
fn number_after<'a>(text: &'a str, prefix: &str) -> Option<(usize, &'a str)> {
    let rest = text.strip_prefix(prefix)?;
    let digits = rest.find(|c: char| !c.is_ascii_digit()).unwrap_or(rest.len());
    Some((rest[..digits].parse().ok()?, &rest[digits..]))
}

/// One layer's text, or `None`.
fn layer(text: &str) -> Option<LayerSpec> {
    if let Some((units, "")) = number_after(text, "fc") {
        return Some(LayerSpec::Dense { units });
    }
    let (filters, rest) = number_after(text, "conv")?;
    let (kernel, rest) = number_after(rest, "k")?;
    let (stride, "") = number_after(rest, "s")? else { return None };
    Some(LayerSpec::Conv { filters, kernel, stride })
}

impl NetSpec {
    /// Young & Tian's (2019) MinAtar DQN: `conv16k3s1,fc128`.
    pub fn minatar() -> Self {
        Self { layers: vec![LayerSpec::Conv { filters: 16, kernel: 3, stride: 1 }, LayerSpec::Dense { units: 128 }] }
    }

    /// Mnih et al.'s (2015) Nature DQN: `conv32k8s4,conv64k4s2,conv64k3s1,fc512`.
    pub fn nature() -> Self {
        let conv = |filters, kernel, stride| LayerSpec::Conv { filters, kernel, stride };
        Self { layers: vec![conv(32, 8, 4), conv(64, 4, 2), conv(64, 3, 1), LayerSpec::Dense { units: 512 }] }
    }

    /// Dense layers only, as `--hidden` gives them.
    pub fn dense(hidden: &[usize]) -> Self {
        Self { layers: hidden.iter().map(|&units| LayerSpec::Dense { units }).collect() }
    }

    /// The layers, in order.
    pub fn layers(&self) -> &[LayerSpec] {
        &self.layers
    }

    /// Parses `--net` text: a preset or layers separated by commas (spaces around
    /// them allowed); sizes of 0 and a convolution after a dense layer are refused.
    pub fn parse(text: &str) -> Result<Self, NetError> {
        match text.trim() {
            "minatar" => return Ok(Self::minatar()),
            "nature" => return Ok(Self::nature()),
            _ => {}
        }
        let mut layers = Vec::new();
        for (i, part) in text.split(',').map(str::trim).enumerate() {
            let index = i + 1;
            let l = layer(part).ok_or_else(|| NetError::Syntax { index, text: part.to_string() })?;
            let zero = match l {
                LayerSpec::Conv { filters: 0, .. } => Some("filters"),
                LayerSpec::Conv { kernel: 0, .. } => Some("kernel"),
                LayerSpec::Conv { stride: 0, .. } => Some("stride"),
                LayerSpec::Dense { units: 0 } => Some("units"),
                _ => None,
            };
            if let Some(what) = zero {
                return Err(NetError::Zero { index, layer: l, what });
            }
            if matches!(l, LayerSpec::Conv { .. }) && matches!(layers.last(), Some(LayerSpec::Dense { .. })) {
                return Err(NetError::ConvAfterDense { index, layer: l });
            }
            layers.push(l);
        }
        Ok(Self { layers })
    }

    /// The convolutions on an observation of `shape`, in order, and the width the
    /// first dense layer (or the output layer) reads: the last image flattened, or the
    /// vector. Refuses a convolution on a vector and a kernel past its input.
    pub fn convolutions(&self, shape: Shape) -> Result<(Vec<Conv2d>, usize), NetError> {
        let mut convs = Vec::new();
        let mut at = match shape {
            Shape::Image { h, w, c } => [h, w, c],
            Shape::Vector(n) => {
                if let Some((i, l)) = self.layers.iter().enumerate().find(|(_, l)| matches!(l, LayerSpec::Conv { .. }))
                {
                    return Err(NetError::ConvOnVector { index: i + 1, layer: *l, n });
                }
                return Ok((convs, n));
            }
        };
        for (i, l) in self.layers.iter().enumerate() {
            let LayerSpec::Conv { filters, kernel, stride } = *l else { break };
            let conv = Conv2d::new(at, filters, kernel, stride).map_err(|e| match e {
                ConvError::KernelTooLarge { kernel, h, w } => {
                    NetError::KernelTooLarge { index: i + 1, layer: *l, kernel, h, w }
                }
                ConvError::Zero { what } => NetError::Zero { index: i + 1, layer: *l, what },
            })?;
            at = conv.output_shape();
            convs.push(conv);
        }
        Ok((convs, at.iter().product()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Presets, layer lists and `--hidden` read as the grammar says, and print back
    /// as they were written.
    #[test]
    fn the_grammar_reads_presets_and_layers() {
        assert_eq!(NetSpec::parse("minatar").unwrap().to_string(), "conv16k3s1,fc128");
        assert_eq!(NetSpec::parse(" nature ").unwrap().to_string(), "conv32k8s4,conv64k4s2,conv64k3s1,fc512");
        let n = NetSpec::parse("conv8k2s2, fc64,fc32").unwrap();
        assert_eq!(
            n.layers(),
            [
                LayerSpec::Conv { filters: 8, kernel: 2, stride: 2 },
                LayerSpec::Dense { units: 64 },
                LayerSpec::Dense { units: 32 }
            ]
        );
        assert_eq!(NetSpec::parse(&n.to_string()).unwrap(), n);
        assert_eq!(NetSpec::dense(&[64, 64]), NetSpec::parse("fc64,fc64").unwrap());
    }

    /// The presets on their papers' inputs: MinAtar's 10 × 10 × 4 gives 8 × 8 × 16 =
    /// 1 024 to its dense layer, Nature's 84 × 84 × 4 gives 7 × 7 × 64 = 3 136.
    #[test]
    fn presets_give_their_papers_sizes() {
        let (convs, flat) = NetSpec::minatar().convolutions(Shape::Image { h: 10, w: 10, c: 4 }).unwrap();
        assert_eq!((convs.len(), flat), (1, 1_024));
        let (convs, flat) = NetSpec::nature().convolutions(Shape::Image { h: 84, w: 84, c: 4 }).unwrap();
        assert_eq!(convs.iter().map(Conv2d::output_shape).collect::<Vec<_>>(), [[20, 20, 32], [9, 9, 64], [7, 7, 64]]);
        assert_eq!(flat, 3_136);
        // Its parameters: the paper's network has about 1.7 M with the 512-unit layer
        // and 18 actions; the convolutions hold 78 K of them.
        assert_eq!(convs.iter().map(Conv2d::num_params).sum::<usize>(), 8_224 + 32_832 + 36_928);
        assert_eq!(NetSpec::dense(&[64]).convolutions(Shape::Vector(4)).unwrap(), (Vec::new(), 4));
    }

    /// Every refusal names the layer: bad text, a size of 0, a convolution after a
    /// dense layer, on a vector, or with a kernel larger than its input.
    #[test]
    fn refusals_name_the_layer() {
        let err = |text: &str| NetSpec::parse(text).unwrap_err().to_string();
        assert!(err("conv16k3,fc128").starts_with("--net layer 1 \"conv16k3\" is not a layer"), "{}", err("conv16k3"));
        assert!(err("fc128,relu").starts_with("--net layer 2 \"relu\" is not a layer"));
        assert_eq!(err("conv16k3s0"), "--net layer 1 conv16k3s0: stride is 0, expected at least 1");
        assert_eq!(err("fc0"), "--net layer 1 fc0: units is 0, expected at least 1");
        assert_eq!(err("fc64,conv8k3s1"), "--net layer 2 conv8k3s1 follows a dense layer: convolutions come first");
        let on_vector = NetSpec::minatar().convolutions(Shape::Vector(4)).unwrap_err();
        assert!(on_vector
            .to_string()
            .starts_with("--net layer 1 conv16k3s1 is a convolution, but the observation is a vector of 4"));
        let big = NetSpec::parse("conv8k3s1,conv8k5s1").unwrap().convolutions(Shape::Image { h: 6, w: 6, c: 1 });
        assert_eq!(
            big.unwrap_err().to_string(),
            "--net layer 2 conv8k5s1: its 5x5 kernel is larger than its 4x4 input"
        );
    }
}
