//! `ppo-lstm`'s loss (docs/comparison-algorithms.md, "Training through time"; sb3-contrib RecurrentPPO): PPO's clipped
//! surrogate, value loss and entropy bonus (eq. 2; ARCHITECTURE.md, "The PPO loss") on whole sequences, with the
//! actor's
//! and the critic's LSTM unrolled through each sequence from its stored start state
//! (back-propagation through time).
//!
//! A minibatch is S sequences padded to a common length L (sequence-major, padding after each
//! sequence's end, as `pad_sequence` lays them out). sb3-contrib evaluates every padded row and
//! then takes each mean over the mask; here the padding rows go through the LSTMs too (they come
//! after every real step of their sequence, so they change nothing) and only the N real rows
//! are selected before [`ppo_loss_on`], so every mean is over real steps only, advantage
//! normalisation included.
use candle_core::Tensor;

use crate::algo::ppo::loss::ppo_loss_on;
use crate::loss::batch::{LossCoefs, LossError, LossOutput, Minibatch};
use crate::model::OptionPolicy;

/// S sequences × L steps of one minibatch.
#[derive(Clone, Debug)]
pub struct SequenceBatch {
    /// Raw observations of the padded layout, S·L × raw_dim (padding rows are zeros).
    pub obs: Tensor,
    /// S × L: 1 where the LSTM state is zeroed before the step (an episode start), else 0.
    pub episode_start: Tensor,
    /// S × 4H: the state `[h_pi, c_pi, h_vf, c_vf]` each sequence starts from.
    pub state0: Tensor,
    /// u32 indices of the N real rows in the padded layout (the mask).
    pub valid: Tensor,
    /// The PPO quantities of the N real steps in `valid` order (n = 1: `log_pi_old`, `adv`,
    /// `returns`, `actions`; `obs` gives N).
    pub steps: Minibatch,
}

/// The masked clipped surrogate + `vf_coef` · value loss − `ent_coef` · entropy of `model` (a
/// recurrent one-option net) on `batch`.
pub fn recurrent_ppo_loss(model: &OptionPolicy, batch: &SequenceBatch, c: &LossCoefs) -> Result<LossOutput, LossError> {
    let lstm = model.lstm().ok_or(LossError::Options {
        algo: "PPO-LSTM",
        needed: "an LSTM policy (model.lstm_hidden_size > 0)",
        n: model.spec().n_options,
    })?;
    let dt = model.dtype();
    let feats = model.features(&batch.obs)?;
    let (pi, vf) = lstm.latents(&feats, &batch.episode_start.to_dtype(dt)?, &batch.state0.to_dtype(dt)?)?;
    let pi = pi.index_select(&batch.valid, 0)?;
    let vf = vf.index_select(&batch.valid, 0)?;
    ppo_loss_on(model, &pi, &vf, &batch.steps, c)
}
