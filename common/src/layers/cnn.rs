//! The NatureCNN features extractor of a flat-parameter network ([`CnnLayout`]): convolutions
//! one sample at a time ([`Conv`]), then the flattened features through one GEMM over all rows
//! (`features.linear`, ReLU). The frames' /255 is folded into the first convolution's product.
//! Used by the acting mirror over a batch of envs and by the fast trainer over a minibatch
//! slice, with the forward outputs kept in a [`CnnWork`] for the backward pass.

use super::conv::Conv;
use super::linear::Linear;
use super::minibatch::{act_backward, Band, BandMut};
use crate::model::layout::LinearLayer;
use crate::model::nature_cnn::{CnnLayout, ConvLayer};
use crate::model::Activation;

/// SB3's `preprocess_obs` for image spaces: frames 0..=255 to [0, 1].
const PIXEL_SCALE: f32 = 1.0 / 255.0;

/// The extractor's layers and where their parameters lie in a flat buffer.
#[derive(Clone, Debug)]
pub struct Cnn {
    convs: Vec<Conv>,
    linear: Linear,
    /// Whether `features.linear`'s weight is stored transposed ([`Cnn::store_linear_t`]).
    linear_t: bool,
}

/// One slice's forward outputs and backward scratch, reused between calls.
#[derive(Debug, Default)]
pub struct CnnWork {
    /// Each convolution's outputs, rows × its output length.
    ys: Vec<Vec<f32>>,
    /// Patch matrix (or its transpose, in the forward) and its gradient, one sample at a time.
    patches: Vec<f32>,
    /// The input split by column phase, for [`Conv::columns`].
    phases: Vec<f32>,
    dpatches: Vec<f32>,
    /// dL/d(last convolution's outputs), rows × its output length.
    dflat: Vec<f32>,
    /// dL/d(a convolution's input), one sample, ping-ponged between layers.
    dx: Vec<f32>,
    dy: Vec<f32>,
}

impl Cnn {
    /// The layers of `layout`, each kernel or linear layer placed by `conv` and `linear`.
    pub fn build<E>(
        layout: &CnnLayout,
        mut conv: impl FnMut(&ConvLayer) -> Result<Conv, E>,
        linear: impl FnOnce(&LinearLayer) -> Result<Linear, E>,
    ) -> Result<Self, E> {
        Ok(Self {
            convs: layout.convs.iter().map(&mut conv).collect::<Result<Vec<_>, E>>()?,
            linear: linear(&layout.linear)?,
            linear_t: false,
        })
    }

    /// Transposes `features.linear`'s weight in `params` to `in × out` and reads it so from then
    /// on: the acting mirror's groups of a few rows multiply 2–3× faster by it ([`Linear::forward_stored_t`]).
    /// Training's backward reads `out × in`, so a transposed extractor has no [`Cnn::backward`].
    pub fn store_linear_t(&mut self, params: &mut [f32]) {
        assert!(!self.linear_t, "the linear weight is already transposed");
        let (inp, out, at) = (self.linear.inp, self.linear.out, self.linear.weight);
        let w = params[at..at + inp * out].to_vec();
        for (o, row) in w.chunks_exact(inp).enumerate() {
            for (i, v) in row.iter().enumerate() {
                params[at + i * out + o] = *v;
            }
        }
        self.linear_t = true;
    }

    /// Values of one raw observation.
    pub fn in_len(&self) -> usize {
        self.convs[0].in_len()
    }

    /// Width of the features.
    pub fn out(&self) -> usize {
        self.linear.out
    }

    /// Multiply-adds of one sample's forward.
    pub fn macs(&self) -> usize {
        self.convs.iter().map(Conv::macs).sum::<usize>() + self.linear.macs()
    }

    /// Features of `rows` raw observations `obs` (0..=255, `C·H·W` each) into `feats`
    /// (rows × 512); the convolutions' outputs stay in `work` for [`Cnn::backward`].
    pub fn forward(&self, params: &[f32], obs: &[f32], rows: usize, work: &mut CnnWork, feats: &mut Vec<f32>) {
        work.ys.resize_with(self.convs.len(), Vec::new);
        for (k, conv) in self.convs.iter().enumerate() {
            let (done, rest) = work.ys.split_at_mut(k);
            let y = &mut rest[0];
            y.resize(rows * conv.out_len(), 0.0);
            let (input, scale) = if k == 0 {
                (obs, PIXEL_SCALE)
            } else {
                (done[k - 1].as_slice(), 1.0)
            };
            for (b, out) in y.chunks_exact_mut(conv.out_len()).enumerate() {
                let x = &input[b * conv.in_len()..(b + 1) * conv.in_len()];
                conv.forward(params, x, scale, (&mut work.phases, &mut work.patches), out);
            }
        }
        let flat = work.ys.last().expect("NatureCNN has convolutions");
        feats.resize(rows * self.linear.out, 0.0);
        let (x, y) = (Band::new(flat, self.linear.inp), BandMut::new(feats, self.linear.out));
        if self.linear_t {
            self.linear.forward_stored_t(params, x, y, rows, Some(Activation::Relu));
        } else {
            self.linear.forward(params, x, y, rows, Some(Activation::Relu));
        }
    }

    /// From `dfeats` = dL/d(features) (consumed), writes every parameter gradient of the
    /// extractor; `obs`, `feats` and `work` are those of the last [`Cnn::forward`].
    pub fn backward(
        &self,
        params: &[f32],
        grads: &mut [f32],
        (obs, feats): (&[f32], &[f32]),
        rows: usize,
        work: &mut CnnWork,
        dfeats: &mut [f32],
    ) {
        assert!(
            !self.linear_t,
            "an extractor with a transposed linear weight has no backward"
        );
        let out = self.linear.out;
        act_backward(Activation::Relu, feats, out, &mut dfeats[..rows * out], out);
        let last = self.convs.len() - 1;
        work.dflat.resize(rows * self.linear.inp, 0.0);
        self.linear.backward(
            params,
            grads,
            Band::new(&work.ys[last], self.linear.inp),
            dfeats,
            rows,
            Some((BandMut::new(&mut work.dflat, self.linear.inp), false)),
        );
        let CnnWork {
            ys,
            patches,
            phases: _,
            dpatches,
            dflat,
            dx,
            dy,
        } = work;
        for b in 0..rows {
            for (k, conv) in self.convs.iter().enumerate().rev() {
                let n_out = conv.out_len();
                let y = &ys[k][b * n_out..(b + 1) * n_out];
                if k == last {
                    dy.clear();
                    dy.extend_from_slice(&dflat[b * n_out..(b + 1) * n_out]);
                } else {
                    std::mem::swap(dy, dx);
                }
                let (x, scale) = if k == 0 {
                    (&obs[b * conv.in_len()..(b + 1) * conv.in_len()], PIXEL_SCALE)
                } else {
                    (&ys[k - 1][b * conv.in_len()..(b + 1) * conv.in_len()], 1.0)
                };
                // The frames need no gradient.
                let want_dx = k > 0;
                if want_dx {
                    dx.clear();
                    dx.resize(conv.in_len(), 0.0);
                }
                conv.backward(
                    params,
                    grads,
                    (x, y, scale),
                    dy,
                    b == 0,
                    (patches, dpatches),
                    want_dx.then_some(dx.as_mut_slice()),
                );
            }
        }
    }
}
