//! An MLP trunk `h_k = act(W_k·h_{k−1} + b_k)` of [`Linear`] layers, tanh or ReLU after every
//! layer (SB3 MlpPolicy's `mlp_extractor`), with the passes of both kernels: one sample at a
//! time for acting, and the minibatch forward and backward for training.

use super::linear::Linear;
use super::minibatch::{act_backward, Band, BandMut};
use super::sample::ActingParams;
use crate::model::layout::{LinearLayer, TrunkLayout};
use crate::model::Activation;

/// A trunk; no layers is the identity (SB3's `net_arch=[]`).
#[derive(Clone, Debug)]
pub struct Trunk {
    inp: usize,
    layers: Vec<Linear>,
    act: Activation,
}

impl Trunk {
    /// The trunk of `layout`, each layer placed by `linear`.
    pub fn build<E>(layout: &TrunkLayout, linear: impl FnMut(&LinearLayer) -> Result<Linear, E>) -> Result<Self, E> {
        Ok(Self {
            inp: layout.inp,
            layers: layout.layers.iter().map(linear).collect::<Result<Vec<_>, E>>()?,
            act: layout.activation,
        })
    }

    /// Output width (the input width when there are no layers).
    pub fn out(&self) -> usize {
        self.layers.last().map_or(self.inp, |l| l.out)
    }

    /// Multiply-adds of one sample's forward.
    pub fn macs(&self) -> usize {
        self.layers.iter().map(Linear::macs).sum()
    }

    /// Acting: writes act(…act(W_0·x)…) of one sample into `out` (length = last width), using
    /// `tmp` as scratch; forward ping-pongs between the two buffers.
    pub fn forward_sample(&self, params: &ActingParams, x: &[f32], tmp: &mut Vec<f32>, out: &mut Vec<f32>) {
        if self.layers.is_empty() {
            out.clear();
            out.extend_from_slice(x);
            return;
        }
        for (k, layer) in self.layers.iter().enumerate() {
            out.resize(layer.out, 0.0);
            layer.forward_sample(params, if k == 0 { x } else { tmp.as_slice() }, out);
            self.act.apply_f32(out);
            // This layer's output becomes the next layer's input.
            std::mem::swap(tmp, out);
        }
        std::mem::swap(tmp, out);
    }

    /// Training: every layer's output for `rows` inputs `x` into `hs` (one buffer per layer).
    pub fn forward(&self, params: &[f32], x: &[f32], rows: usize, hs: &mut Vec<Vec<f32>>) {
        hs.resize_with(self.layers.len(), Vec::new);
        for (k, layer) in self.layers.iter().enumerate() {
            let (done, rest) = hs.split_at_mut(k);
            let y = &mut rest[0];
            y.resize(rows * layer.out, 0.0);
            let input = if k == 0 { x } else { &done[k - 1] };
            layer.forward(
                params,
                Band::new(input, layer.inp),
                BandMut::new(y, layer.out),
                rows,
                Some(self.act),
            );
        }
    }

    /// Training: from `dh` = dL/d(last output) (consumed), writes the trunk's parameter
    /// gradients, and adds dL/dx into `dx` when asked (the features of a NatureCNN need it);
    /// `x` is the trunk's input and `hs` each layer's output from [`Trunk::forward`].
    pub fn backward(
        &self,
        params: &[f32],
        grads: &mut [f32],
        (x, hs): (&[f32], &[Vec<f32>]),
        rows: usize,
        (dh, scratch): (&mut Vec<f32>, &mut Vec<f32>),
        dx: Option<&mut [f32]>,
    ) {
        let mut dx = dx;
        if self.layers.is_empty() {
            if let Some(dx) = dx {
                dx.iter_mut().zip(&dh[..rows * self.inp]).for_each(|(d, g)| *d += g);
            }
            return;
        }
        for (k, layer) in self.layers.iter().enumerate().rev() {
            act_backward(self.act, &hs[k], layer.out, dh, layer.out);
            if k == 0 {
                let dx = dx.take().map(|d| (BandMut::new(d, layer.inp), true));
                layer.backward(params, grads, Band::new(x, layer.inp), dh, rows, dx);
            } else {
                scratch.resize(rows * layer.inp, 0.0);
                let dx = BandMut::new(scratch, layer.inp);
                layer.backward(
                    params,
                    grads,
                    Band::new(&hs[k - 1], layer.inp),
                    dh,
                    rows,
                    Some((dx, false)),
                );
                std::mem::swap(dh, scratch);
            }
        }
    }
}
