//! The one-sample kernel of a [`Linear`] layer, for acting: `y = W·x + b` with `W` stored
//! transposed (`in × out`) in [`ActingParams`], so a layer is a sequence of contiguous axpys
//! over `y` that vectorise.
//!
//! Weights are read by checkpoint key and checked against the shapes the spec implies, so a
//! checkpoint of another architecture is an error, not a silent misread.

use candle_core::Tensor;

use super::linear::Linear;
use super::trunk::Trunk;
use crate::model::layout::{LinearLayer, TrunkLayout};
use crate::model::named_tensor::read;
use crate::model::ModelError;

/// The acting mirror's layer parameters in one buffer: per layer its weight transposed
/// (`in × out`, row `i` is column `i` of W), then its bias.
#[derive(Clone, Debug, Default)]
pub struct ActingParams {
    values: Vec<f32>,
}

impl ActingParams {
    /// Reads the weights of `layer`, checked against its shape, into the buffer; the layer
    /// returned points at them.
    pub fn linear(&mut self, get: &dyn Fn(&str) -> Option<Tensor>, layer: &LinearLayer) -> Result<Linear, ModelError> {
        let (in_dim, out_dim) = (layer.inp, layer.out);
        let w = read(get, &layer.weight(), &[out_dim, in_dim])?;
        let bias = read(get, &layer.bias(), &[out_dim])?;
        let weight = self.values.len();
        self.values.resize(weight + in_dim * out_dim, 0.0);
        let wt = &mut self.values[weight..];
        for o in 0..out_dim {
            for i in 0..in_dim {
                wt[i * out_dim + o] = w[o * in_dim + i];
            }
        }
        let bias_at = self.values.len();
        self.values.extend_from_slice(&bias);
        Ok(Linear::at(layer, weight, bias_at))
    }

    /// Reads the layers of `layout` into the buffer.
    pub fn trunk(&mut self, get: &dyn Fn(&str) -> Option<Tensor>, layout: &TrunkLayout) -> Result<Trunk, ModelError> {
        Trunk::build(layout, |l| self.linear(get, l))
    }
}

impl Linear {
    /// `y = W·x + b` for one sample, `W` and `b` read from `params`; `y.len() == out`,
    /// `x.len() == inp`.
    ///
    /// Four input rows per pass over `y` (fewer loads/stores of `y`); rows whose four inputs
    /// are all zero (one-hot features) are skipped.
    pub fn forward_sample(&self, params: &ActingParams, x: &[f32], y: &mut [f32]) {
        let out = self.out;
        let wt = &params.values[self.weight..self.weight + self.inp * out];
        y.copy_from_slice(&params.values[self.bias..self.bias + out]);
        let mut rows = wt.chunks_exact(4 * out);
        let mut xs = x.chunks_exact(4);
        for (block, x4) in (&mut rows).zip(&mut xs) {
            if x4.iter().all(|v| *v == 0.0) {
                continue;
            }
            let (w0, rest) = block.split_at(out);
            let (w1, rest) = rest.split_at(out);
            let (w2, w3) = rest.split_at(out);
            let (a, b, c, d) = (x4[0], x4[1], x4[2], x4[3]);
            for ((((yo, p), q), r), s) in y.iter_mut().zip(w0).zip(w1).zip(w2).zip(w3) {
                *yo += a * p + b * q + c * r + d * s;
            }
        }
        for (xi, row) in xs.remainder().iter().zip(rows.remainder().chunks_exact(out)) {
            if *xi != 0.0 {
                y.iter_mut().zip(row).for_each(|(yo, w)| *yo += xi * w);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_blocks_match_naive_product() {
        // 7 inputs: one block of four plus a remainder of three, with a zero block skipped.
        let (in_dim, out_dim) = (7, 5);
        let wt: Vec<f32> = (0..in_dim * out_dim)
            .map(|i| ((i * 37 % 11) as f32 - 5.0) / 7.0)
            .collect();
        let bias = [0.5, -0.25, 0.0, 1.0, 2.0];
        let params = ActingParams {
            values: wt.iter().chain(&bias).copied().collect(),
        };
        let layer = Linear {
            weight: 0,
            bias: in_dim * out_dim,
            inp: in_dim,
            out: out_dim,
        };
        for x in [
            vec![1.0f32, -2.0, 0.5, 3.0, 0.0, 1.5, -1.0],
            vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0],
        ] {
            let mut y = vec![0.0; out_dim];
            layer.forward_sample(&params, &x, &mut y);
            for (o, yo) in y.iter().enumerate() {
                let want: f32 = bias[o] + (0..in_dim).map(|i| x[i] * wt[i * out_dim + o]).sum::<f32>();
                assert!((yo - want).abs() < 1e-5, "y[{o}] = {yo}, want {want}");
            }
        }
    }
}
