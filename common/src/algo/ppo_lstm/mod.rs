//! PPO-LSTM (docs/comparison-algorithms.md, "PPO-LSTM"): PPO with LSTMs after the features,
//! trained on whole sequences with BPTT by [`recurrent_ppo_loss`], so it has no
//! flat-minibatch loss and no fast-path loss.

pub mod loss;

pub use loss::{recurrent_ppo_loss, SequenceBatch};

use super::{Algorithm, CandleLossFn, FastLossFn};
use crate::config::Algo;
use crate::fast::FastError;
use crate::option_math::Backward;

/// PPO with an LSTM actor and critic.
#[derive(Clone, Copy, Debug)]
pub struct PpoLstm;

impl Algorithm for PpoLstm {
    fn id(&self) -> Algo {
        Algo::PpoLstm
    }

    fn backward(&self, _state0_recorded: bool) -> Backward {
        Backward::OptionGae
    }

    fn candle_loss(&self) -> Option<CandleLossFn> {
        None
    }

    fn fast_loss(&self, _n_options: usize) -> Result<FastLossFn, FastError> {
        Err(FastError::Recurrent)
    }

    fn adv_shape(&self, _n: usize) -> Vec<usize> {
        vec![1]
    }
}
