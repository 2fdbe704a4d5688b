//! SOAP (ARCHITECTURE.md, "The SOAP loss"): GOA advantages over causal option weights ζ/α, on
//! both the candle and the fast path.

pub mod fast;
pub mod loss;

pub use loss::soap_loss;

use super::{Algorithm, CandleLossFn, FastLossFn};
use crate::config::Algo;
use crate::fast::FastError;
use crate::option_math::Backward;

/// Sequential Option Advantage Propagation.
#[derive(Clone, Copy, Debug)]
pub struct Soap;

impl Algorithm for Soap {
    fn id(&self) -> Algo {
        Algo::Soap
    }

    fn backward(&self, _state0_recorded: bool) -> Backward {
        Backward::Goa
    }

    fn candle_loss(&self) -> Option<CandleLossFn> {
        Some(loss::soap_loss)
    }

    fn fast_loss(&self, _n_options: usize) -> Result<FastLossFn, FastError> {
        Ok(fast::loss)
    }
}
