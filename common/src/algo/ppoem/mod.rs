//! PPOEM (ARCHITECTURE.md, "Losses"): the forward-backward posterior J and the PPOEM GAE Q, on
//! both the candle and the fast path.

pub mod fast;
pub mod loss;

pub use loss::ppoem_loss;

use super::{Algorithm, CandleLossFn, FastLossFn};
use crate::config::Algo;
use crate::fast::FastError;
use crate::option_math::Backward;

/// PPO via Expectation Maximisation.
#[derive(Clone, Copy, Debug)]
pub struct Ppoem;

impl Algorithm for Ppoem {
    fn id(&self) -> Algo {
        Algo::Ppoem
    }

    fn backward(&self, _state0_recorded: bool) -> Backward {
        Backward::Posterior
    }

    fn candle_loss(&self) -> Option<CandleLossFn> {
        Some(loss::ppoem_loss)
    }

    fn fast_loss(&self, _n_options: usize) -> Result<FastLossFn, FastError> {
        Ok(fast::loss)
    }

    fn adv_shape(&self, n: usize) -> Vec<usize> {
        vec![n, n]
    }

    fn gathers_joint(&self) -> bool {
        true
    }
}
