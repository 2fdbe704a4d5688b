//! PPOC (docs/comparison-algorithms.md, "PPOC and DAC"): a sampled option, a termination β(s)
//! and an option policy π_Ω(z|s); candle only.

use super::{Algorithm, CandleLossFn, PrevOption};
use crate::config::Algo;

/// PPO option-critic.
#[derive(Clone, Copy, Debug)]
pub struct Ppoc;

impl Algorithm for Ppoc {
    fn id(&self) -> Algo {
        Algo::Ppoc
    }

    fn candle_loss(&self) -> Option<CandleLossFn> {
        Some(crate::loss::ppoc_loss)
    }

    fn prev_option(&self) -> PrevOption {
        PrevOption::IfRecorded
    }
}
