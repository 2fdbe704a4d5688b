//! Plain PPO without options (n = 1, no transition model), on both the candle and the fast
//! path; the fast path refuses a model with more than one option.

use std::ops::Range;

use super::{Algorithm, CandleLossFn, FastLossFn};
use crate::config::Algo;
use crate::fast::loss::LossSums;
use crate::fast::{FastError, FlatBatch, Workspace};
use crate::loss::LossCoefs;

/// Proximal Policy Optimisation.
#[derive(Clone, Copy, Debug)]
pub struct Ppo;

impl Algorithm for Ppo {
    fn id(&self) -> Algo {
        Algo::Ppo
    }

    fn candle_loss(&self) -> Option<CandleLossFn> {
        Some(crate::loss::ppo_loss)
    }

    fn fast_loss(&self, n_options: usize) -> Result<FastLossFn, FastError> {
        if n_options != 1 {
            return Err(FastError::Options(n_options));
        }
        Ok(fast_ppo)
    }

    fn adv_shape(&self, _n: usize) -> Vec<usize> {
        vec![1]
    }
}

/// [`crate::fast::loss::ppo`] in the shape of a [`FastLossFn`] (PPO has one option, so `n` is 1).
fn fast_ppo(ws: &mut Workspace, mb: &FlatBatch, adv: &[f32], rows: Range<usize>, _n: usize, c: &LossCoefs) -> LossSums {
    crate::fast::loss::ppo(ws, mb, adv, rows, c)
}
