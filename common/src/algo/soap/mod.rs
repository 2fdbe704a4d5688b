//! SOAP (ARCHITECTURE.md, "The SOAP loss"): GOA advantages over causal option weights ζ/α, on
//! both the candle and the fast path.

use super::{Algorithm, CandleLossFn, FastLossFn};
use crate::config::Algo;
use crate::fast::FastError;

/// Sequential Option Advantage Propagation.
#[derive(Clone, Copy, Debug)]
pub struct Soap;

impl Algorithm for Soap {
    fn id(&self) -> Algo {
        Algo::Soap
    }

    fn candle_loss(&self) -> Option<CandleLossFn> {
        Some(crate::loss::soap_loss)
    }

    fn fast_loss(&self, _n_options: usize) -> Result<FastLossFn, FastError> {
        Ok(crate::fast::loss::soap)
    }
}
