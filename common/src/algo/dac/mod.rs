//! DAC (docs/comparison-algorithms.md, "PPOC and DAC"): the high MDP over options and the low
//! MDP over actions, each trained with PPO on the same samples; candle only.

pub mod loss;

pub use loss::dac_loss;

use super::{Algorithm, CandleLossFn, PrevOption};
use crate::config::Algo;
use crate::option_math::Backward;
use crate::option_math::Targets;

/// Double Actor-Critic.
#[derive(Clone, Copy, Debug)]
pub struct Dac;

impl Algorithm for Dac {
    fn id(&self) -> Algo {
        Algo::Dac
    }

    fn backward(&self, _state0_recorded: bool) -> Backward {
        Backward::TwoMdps
    }

    fn candle_loss(&self) -> Option<CandleLossFn> {
        Some(loss::dac_loss)
    }

    fn adv_shape(&self, _n: usize) -> Vec<usize> {
        vec![2]
    }

    fn returns_width(&self, _n: usize) -> usize {
        2
    }

    fn prev_option(&self) -> PrevOption {
        PrevOption::Always
    }

    /// `adv` = [A_low, A_high] and `returns` = [R_low, R_high] per sample
    /// (docs/comparison-algorithms.md, "The option-critic losses").
    fn gather_targets(
        &self,
        targets: &Targets<f32>,
        idx: &[usize],
        _n: usize,
        adv: &mut Vec<f32>,
        returns: &mut Vec<f32>,
    ) {
        adv.clear();
        returns.clear();
        for &i in idx {
            let (low, high) = (&targets.dac_low[2 * i..2 * i + 2], &targets.dac_high[2 * i..2 * i + 2]);
            adv.extend_from_slice(&[low[0], high[0]]);
            returns.extend_from_slice(&[low[1], high[1]]);
        }
    }
}
