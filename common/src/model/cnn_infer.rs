//! The NatureCNN of the acting mirror: the fast path's kernels ([`crate::layers::Cnn`]) over
//! weights copied out of named tensors, run over a batch of envs in groups of [`GROUP`] rows
//! spread over the rayon pool (a batch of one group runs on the calling thread).
//!
//! Every group has exactly [`GROUP`] rows (the last is padded), so a sample's features are the
//! same bits whatever the batch it came in: an actor with 4 envs and the learner's own 8 envs
//! act alike, which keeps a sync distributed run equal to the in-process one.

use std::collections::HashMap;

use candle_core::{DType, Tensor};
use rayon::prelude::*;

use super::layout::LinearLayer;
use super::named_tensor;
use super::nature_cnn::{CnnLayout, ConvLayer};
use super::ModelError;
use crate::layers::{Cnn, CnnWork, Conv, Linear};

/// Rows of one GEMM of the features' linear layer.
const GROUP: usize = 4;

thread_local! {
    /// Each acting thread's scratch (outputs, features and a padded group), kept between calls
    /// so a step allocates nothing.
    static WORK: std::cell::RefCell<(CnnWork, Vec<f32>, Vec<f32>)> = std::cell::RefCell::default();
}

/// The extractor and its parameters in the fast path's orientation, `features.linear`'s weight
/// stored transposed for the acting groups' products.
#[derive(Clone, Debug)]
pub struct CnnMirror {
    cnn: Cnn,
    params: Vec<f32>,
}

impl CnnMirror {
    /// Copies the extractor of `[C, H, W]` images out of named tensors (`features.*`, any float
    /// dtype).
    pub fn from_tensors(get: &dyn Fn(&str) -> Option<Tensor>, shape: [usize; 3]) -> Result<Self, ModelError> {
        let layout = CnnLayout::nature(shape).map_err(ModelError::InvalidSpec)?;
        let mut params = Vec::new();
        let mut at = HashMap::new();
        for (name, dims) in layout.params() {
            let t = named_tensor::fetch(get, &name, &dims)?.to_dtype(DType::F32)?;
            at.insert(name, params.len());
            params.extend(t.flatten_all()?.to_vec1::<f32>()?);
        }
        let mut cnn = Cnn::build(
            &layout,
            |c: &ConvLayer| Ok::<_, ModelError>(Conv::at(c, at[&c.weight()], at[&c.bias()])),
            |l: &LinearLayer| Ok(Linear::at(l, at[&l.weight()], at[&l.bias()])),
        )?;
        cnn.store_linear_t(&mut params);
        Ok(Self { cnn, params })
    }

    /// Features (B × 512) of `batch` raw observations (0..=255) into `out`.
    pub fn features(&self, obs: &[f32], batch: usize, out: &mut Vec<f32>) {
        let (raw, width) = (self.cnn.in_len(), self.cnn.out());
        out.resize(batch * width, 0.0);
        let group = |work: &mut CnnWork,
                     feats: &mut Vec<f32>,
                     padded: &mut Vec<f32>,
                     (rows_out, rows_in): (&mut [f32], &[f32])| {
            if rows_in.len() == GROUP * raw {
                self.cnn.forward(&self.params, rows_in, GROUP, work, feats);
            } else {
                padded.clear();
                padded.extend_from_slice(rows_in);
                padded.resize(GROUP * raw, 0.0);
                self.cnn.forward(&self.params, padded, GROUP, work, feats);
            }
            rows_out.copy_from_slice(&feats[..rows_out.len()]);
        };
        let run = |rows| WORK.with_borrow_mut(|(work, feats, padded)| group(work, feats, padded, rows));
        if batch <= GROUP {
            // One group: on the calling thread (an acting lane's own), not handed to the pool.
            run((&mut out[..], &obs[..batch * raw]));
        } else {
            out.par_chunks_mut(GROUP * width)
                .zip(obs[..batch * raw].par_chunks(GROUP * raw))
                .for_each(run);
        }
    }
}
