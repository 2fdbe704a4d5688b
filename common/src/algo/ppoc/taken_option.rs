//! [`TakenOptionPpo`]: PPO on the sub-policy and value of the option acted with, the part both
//! PPOC forms (`loss`, `shared_beta`) share.
use candle_core::Tensor;

use crate::loss::batch::{batch_len, clipped_surrogate, field, LossCoefs, LossError, LossOutput, Minibatch};
use crate::loss::normalize::normalize_adv;
use crate::model::OptionPolicy;

/// PPO on the sub-policy and value of the taken option z_t, the part both PPOC forms share.
pub(crate) struct TakenOptionPpo {
    /// `L_pi + vf_coef·L_v − ent_coef·H` with the logged scalars.
    pub ppo: LossOutput,
    /// The features the heads read (B × feature_dim).
    pub feats: Tensor,
    /// ζ, the one-hot of z_t (B × n).
    pub zeta: Tensor,
    /// Â at z_t, normalised when `norm_adv`, without gradient (B × 1).
    pub adv: Tensor,
    /// The current option values Q(s, ·) (B × n, with gradient).
    pub values: Tensor,
    /// The value targets R (B × n; the losses read the entry of z_t).
    pub returns: Tensor,
}

impl TakenOptionPpo {
    /// The entry of z_t of a B × n tensor, as B × 1.
    pub fn taken(&self, t: &Tensor) -> candle_core::Result<Tensor> {
        t.mul(&self.zeta)?.sum_keepdim(1)
    }
}

/// The shared PPO part on one minibatch (see [`TakenOptionPpo`]).
pub(crate) fn taken_option_ppo(
    model: &OptionPolicy,
    mb: &Minibatch,
    c: &LossCoefs,
) -> Result<TakenOptionPpo, LossError> {
    let n = model.spec().n_options;
    let b = batch_len(mb)?;
    let dt = model.dtype();
    let zeta = field(&mb.zeta, "zeta (one-hot option)", &[b, n], dt)?;
    let log_pi_old = field(&mb.log_pi_old, "log_pi_old", &[b, n], dt)?;
    let returns = field(&mb.returns, "returns", &[b, n], dt)?;
    let adv = field(&mb.adv, "adv (PPOC A)", &[b, n], dt)?;

    let feats = model.features(&mb.obs)?;
    let (log_pi, entropy) = model.log_prob_entropy(&feats, &mb.actions)?;
    let taken = |t: &Tensor| t.mul(&zeta)?.sum_keepdim(1);
    let adv = taken(&adv)?;
    let adv = if c.norm_adv { normalize_adv(&adv)? } else { adv.detach() };
    let log_ratio = taken(&log_pi)?.sub(&taken(&log_pi_old)?)?;
    let (policy_loss, ratio) = clipped_surrogate(&adv, &log_ratio, c.clip_coef)?;
    let values = model.values(&feats)?;
    let value_loss = taken(&returns.sub(&values)?.sqr()?)?.mean_all()?;
    let entropy_mean = taken(&entropy)?.mean_all()?;
    Ok(TakenOptionPpo {
        ppo: LossOutput::combine(&policy_loss, &value_loss, &entropy_mean, c, &ratio, Some(&log_ratio))?,
        feats,
        zeta,
        adv,
        values,
        returns,
    })
}
