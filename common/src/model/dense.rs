//! Plain-f32 layers of the inference mirror: `y = W·x + b` with `W` stored transposed
//! (`in × out`), so a layer is a sequence of contiguous axpys over `y` that vectorise, and
//! the trunk `h_k = act(W_k·h_{k−1} + b_k)` (tanh or ReLU) built from them.
//!
//! Weights are read by checkpoint key and checked against the shapes the spec implies, so a
//! checkpoint of another architecture is an error, not a silent misread.

use candle_core::{DType, Tensor};

use super::activation::Activation;
use super::layout::{LinearLayer, TrunkLayout};
use super::spec::ModelError;

/// One linear layer `y = W·x + b` with `W` stored transposed.
#[derive(Clone, Debug)]
pub(crate) struct Dense {
    pub(crate) out_dim: usize,
    /// `in_dim × out_dim`, row `i` is column `i` of W.
    wt: Vec<f32>,
    bias: Vec<f32>,
}

impl Dense {
    /// Reads the weights of `layer`, checked against its shape.
    pub(crate) fn load(get: &dyn Fn(&str) -> Option<Tensor>, layer: &LinearLayer) -> Result<Self, ModelError> {
        let (in_dim, out_dim) = (layer.inp, layer.out);
        let w = read(get, &layer.weight(), &[out_dim, in_dim])?;
        let bias = read(get, &layer.bias(), &[out_dim])?;
        let mut wt = vec![0.0; in_dim * out_dim];
        for o in 0..out_dim {
            for i in 0..in_dim {
                wt[i * out_dim + o] = w[o * in_dim + i];
            }
        }
        Ok(Self { out_dim, wt, bias })
    }

    /// `y = W·x + b`; `y.len() == out_dim`, `x.len() == in_dim`.
    ///
    /// Four input rows per pass over `y` (fewer loads/stores of `y`); rows whose four inputs
    /// are all zero (one-hot features) are skipped.
    pub(crate) fn forward(&self, x: &[f32], y: &mut [f32]) {
        let out = self.out_dim;
        y.copy_from_slice(&self.bias);
        let mut rows = self.wt.chunks_exact(4 * out);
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

/// A trunk; forward ping-pongs between two scratch buffers.
#[derive(Clone, Debug)]
pub(crate) struct Trunk {
    layers: Vec<Dense>,
    activation: Activation,
}

impl Trunk {
    /// Reads the layers of `layout`.
    pub(crate) fn load(get: &dyn Fn(&str) -> Option<Tensor>, layout: &TrunkLayout) -> Result<Self, ModelError> {
        let layers = layout
            .layers
            .iter()
            .map(|l| Dense::load(get, l))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            layers,
            activation: layout.activation,
        })
    }

    /// Writes act(…act(W_0·x)…) into `out` (length = last width), using `tmp` as scratch.
    pub(crate) fn forward(&self, x: &[f32], tmp: &mut Vec<f32>, out: &mut Vec<f32>) {
        if self.layers.is_empty() {
            // An empty trunk is the identity (SB3's `net_arch=[]`).
            out.clear();
            out.extend_from_slice(x);
            return;
        }
        for (k, layer) in self.layers.iter().enumerate() {
            out.resize(layer.out_dim, 0.0);
            layer.forward(if k == 0 { x } else { tmp.as_slice() }, out);
            self.activation.apply_f32(out);
            // This layer's output becomes the next layer's input.
            std::mem::swap(tmp, out);
        }
        std::mem::swap(tmp, out);
    }
}
/// A named tensor, checked against the shape the spec implies.
pub(crate) fn fetch(get: &dyn Fn(&str) -> Option<Tensor>, name: &str, shape: &[usize]) -> Result<Tensor, ModelError> {
    let t = get(name).ok_or_else(|| ModelError::MissingParam(name.to_string()))?;
    if t.dims() != shape {
        return Err(ModelError::ParamShape {
            name: name.to_string(),
            expected: shape.to_vec(),
            got: t.dims().to_vec(),
        });
    }
    Ok(t)
}

/// A named tensor as f32 values, checked against the shape the spec implies.
pub(crate) fn read(get: &dyn Fn(&str) -> Option<Tensor>, name: &str, shape: &[usize]) -> Result<Vec<f32>, ModelError> {
    Ok(fetch(get, name, shape)?
        .to_dtype(DType::F32)?
        .flatten_all()?
        .to_vec1::<f32>()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dense_blocks_match_naive_product() {
        // 7 inputs: one block of four plus a remainder of three, with a zero block skipped.
        let (in_dim, out_dim) = (7, 5);
        let wt: Vec<f32> = (0..in_dim * out_dim)
            .map(|i| ((i * 37 % 11) as f32 - 5.0) / 7.0)
            .collect();
        let layer = Dense {
            out_dim,
            wt: wt.clone(),
            bias: vec![0.5, -0.25, 0.0, 1.0, 2.0],
        };
        for x in [
            vec![1.0f32, -2.0, 0.5, 3.0, 0.0, 1.5, -1.0],
            vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0],
        ] {
            let mut y = vec![0.0; out_dim];
            layer.forward(&x, &mut y);
            for (o, yo) in y.iter().enumerate() {
                let want: f32 = layer.bias[o] + (0..in_dim).map(|i| x[i] * wt[i * out_dim + o]).sum::<f32>();
                assert!((yo - want).abs() < 1e-5, "y[{o}] = {yo}, want {want}");
            }
        }
    }
}
