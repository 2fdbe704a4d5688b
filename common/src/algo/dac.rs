//! DAC (docs/comparison-algorithms.md, "PPOC and DAC"): the high MDP over options and the low
//! MDP over actions, each trained with PPO on the same samples; candle only.

use super::{Algorithm, CandleLossFn, FastLossFn};
use crate::config::Algo;
use crate::fast::FastError;

/// Double Actor-Critic.
#[derive(Clone, Copy, Debug)]
pub struct Dac;

impl Algorithm for Dac {
    fn id(&self) -> Algo {
        Algo::Dac
    }

    fn candle_loss(&self) -> Option<CandleLossFn> {
        Some(crate::loss::dac_loss)
    }

    fn fast_loss(&self, _n_options: usize) -> Result<FastLossFn, FastError> {
        Err(FastError::Algo(Algo::Dac))
    }
}
