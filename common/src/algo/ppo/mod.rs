//! Plain PPO without options (n = 1, no transition model), on both the candle and the fast
//! path; the fast path refuses a model with more than one option.

pub mod fast;
pub mod loss;

pub use loss::{ppo_loss, ppo_loss_on};

use super::{Algorithm, CandleLossFn, FastLossFn};
use crate::config::Algo;
use crate::fast::FastError;
use crate::option_math::Backward;

/// Proximal Policy Optimisation.
#[derive(Clone, Copy, Debug)]
pub struct Ppo;

impl Algorithm for Ppo {
    fn id(&self) -> Algo {
        Algo::Ppo
    }

    fn backward(&self, _state0_recorded: bool) -> Backward {
        Backward::OptionGae
    }

    fn candle_loss(&self) -> Option<CandleLossFn> {
        Some(loss::ppo_loss)
    }

    fn fast_loss(&self, n_options: usize) -> Result<FastLossFn, FastError> {
        if n_options != 1 {
            return Err(FastError::Options(n_options));
        }
        Ok(fast::loss)
    }

    fn adv_shape(&self, _n: usize) -> Vec<usize> {
        vec![1]
    }
}
