//! PPOC (docs/comparison-algorithms.md, "PPOC and DAC"): a sampled option, a termination β(s)
//! and an option policy π_Ω(z|s); candle only.

pub mod loss;
pub mod shared_beta;
mod taken_option;

pub use loss::ppoc_loss;

use super::{Algorithm, CandleLossFn, PrevOption};
use crate::config::Algo;
use crate::option_math::Backward;

/// PPO option-critic.
#[derive(Clone, Copy, Debug)]
pub struct Ppoc;

impl Algorithm for Ppoc {
    fn id(&self) -> Algo {
        Algo::Ppoc
    }

    /// As the authors' final code (the option drawn before acting, so the rollout records
    /// z_{−1}), GAE along the sampled options, as DAC's low MDP; the soap-rl variant (no
    /// `state0`, the next option drawn after acting) runs the per-option GAE with Ψ = the
    /// option transition H.
    fn backward(&self, state0_recorded: bool) -> Backward {
        if state0_recorded {
            Backward::TakenOption
        } else {
            Backward::OptionGae
        }
    }

    fn candle_loss(&self) -> Option<CandleLossFn> {
        Some(loss::ppoc_loss)
    }

    fn prev_option(&self) -> PrevOption {
        PrevOption::IfRecorded
    }
}
