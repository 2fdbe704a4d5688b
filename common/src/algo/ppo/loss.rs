//! The PPO loss (SB3 / CleanRL), mean over samples, with `r = exp(log π_new(a|s) − log π_old(a|s))`:
//! `L_pi = −min(A·r, A·clip(r, 1−ε, 1+ε))`, `L_v = (R − V)²`, `L = L_pi + vf_coef·L_v − ent_coef·H`.
//!
//! The single-option case of the option policy: n = 1, no transition model needed (a one-option
//! transition model, if present, is ignored since π_ψ ≡ 1). A is normalised over the minibatch
//! when `norm_adv`. SOAP with n = 1 must reproduce this loss and its gradients (ARCHITECTURE.md, "The PPO loss";
//! docs/testing.md).

use crate::loss::batch::{batch_len, clipped_surrogate, field, LossCoefs, LossError, LossOutput, Minibatch};
use crate::loss::normalize::normalize_adv;
use crate::model::OptionPolicy;
use candle_core::Tensor;

/// PPO's clipped surrogate, value loss and entropy bonus on one minibatch of a one-option model.
pub fn ppo_loss(model: &OptionPolicy, mb: &Minibatch, c: &LossCoefs) -> Result<LossOutput, LossError> {
    let feats = model.features(&mb.obs)?;
    ppo_loss_on(model, &feats, &feats, mb, c)
}

/// [`ppo_loss`] with the policy and value trunks fed `pi_in` and `vf_in` (B rows each) instead
/// of the observations' features: `ppo-lstm` passes its actor and critic LSTM outputs here
/// (docs/comparison-algorithms.md, "Training through time"). `mb.obs` only gives the sample count.
pub fn ppo_loss_on(
    model: &OptionPolicy,
    pi_in: &Tensor,
    vf_in: &Tensor,
    mb: &Minibatch,
    c: &LossCoefs,
) -> Result<LossOutput, LossError> {
    let n = model.spec().n_options;
    if n != 1 {
        return Err(LossError::Options {
            algo: "PPO",
            needed: "n_options = 1",
            n,
        });
    }
    let b = batch_len(mb)?;
    let dt = model.dtype();
    let log_pi_old = field(&mb.log_pi_old, "log_pi_old", &[b, 1], dt)?;
    let returns = field(&mb.returns, "returns", &[b, 1], dt)?;
    let adv = field(&mb.adv, "adv (PPO A)", &[b, 1], dt)?;

    let (log_pi, entropy) = model.log_prob_entropy(pi_in, &mb.actions)?;
    let adv = if c.norm_adv { normalize_adv(&adv)? } else { adv };

    let eps = c.clip_coef;
    let log_ratio = log_pi.sub(&log_pi_old)?;
    let (policy_loss, ratio) = clipped_surrogate(&adv, &log_ratio, eps)?;

    let values = model.values(vf_in)?;
    let value_loss = returns.sub(&values)?.sqr()?.mean_all()?;
    let entropy_mean = entropy.mean_all()?;

    LossOutput::combine(&policy_loss, &value_loss, &entropy_mean, c, &ratio, Some(&log_ratio))
}
