//! One linear layer `y = W·x + b` of a flat-parameter network: the shape of its
//! [`LinearLayer`] and the offsets of `W` and `b` in a flat f32 buffer. Its kernels are in
//! [`super::sample`] (one sample, for acting) and [`super::minibatch`] (GEMM, for training).

use crate::model::layout::LinearLayer;

/// A layer's shape and its place in a flat parameter buffer.
///
/// The buffer decides the weight's orientation: in the training buffer (`optim::FlatParams`,
/// candle's layout) `W` is `out × inp` row-major; in an [`super::ActingParams`] it is stored
/// transposed, `inp × out`, for the one-sample kernel.
#[derive(Clone, Debug)]
pub struct Linear {
    /// Offset of the weight.
    pub weight: usize,
    /// Offset of `b` (out).
    pub bias: usize,
    /// Input width.
    pub inp: usize,
    /// Output width.
    pub out: usize,
}

impl Linear {
    /// `layer` with its weight at `weight` and its bias at `bias`.
    pub fn at(layer: &LinearLayer, weight: usize, bias: usize) -> Self {
        Linear {
            weight,
            bias,
            inp: layer.inp,
            out: layer.out,
        }
    }

    /// Multiply-adds of one sample's forward.
    pub fn macs(&self) -> usize {
        self.inp * self.out
    }
}
