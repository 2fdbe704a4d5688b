//! The PPOC loss as the authors' final code trains it (`ppoc/ppo.py` of commit `3ec3ff9`;
//! docs/comparison-algorithms.md, "The option-critic losses"), mean over samples, with z = z_t the option acted with
//! (ζ one-hot),
//! p = z_{t−1} (one-hot, all zeros where step t starts an episode), Â the GAE advantage along the
//! sampled options (normalised over the minibatch when `norm_adv`), Q(s, ·) the option values
//! and `r = exp(log π_new(a|s,z) − log π_old(a|s,z))`:
//!
//! ```text
//! L_pi     = −min(Â·r, Â·clip(r, 1−ε, 1+ε))                    PPO on the sub-policy of z
//! L_v      = (R − Q(s, z))²                                     the taken option's value only
//! L_omega  = −log π_Ω(z|s)·Â                                    option policy, policy gradient
//! H_omega  = −Σ_z' π_Ω(z'|s)·log π_Ω(z'|s)                      its entropy, weight 0.01
//! L_beta   = β(s, p)·(Q(s, p) − V_Ω(s) + 0.01),  V_Ω(s) = Σ_z' π_Ω(z'|s)·Q(s, z')
//! L        = L_pi + vf_coef·L_v − ent_coef·H(π(·|s,z)) + L_beta + L_omega − 0.01·H_omega
//! ```
//!
//! `L_beta` is the option-critic termination gradient (Bacon et al. 2017) with a deliberation
//! margin of 0.01 (the authors' `beta_reg`): terminate p where it is worse than the option
//! policy's average by more than the margin. As in their code, Q and π_Ω inside `L_beta` are the
//! current network's, not constants, so its gradient reaches the value head and π_Ω as well; with
//! p all zeros (an episode start) the term and its gradient vanish, their `1 − episode_start`.
//! This project's variant is in [`super::ppoc_shared_beta`], chosen by
//! `options.ppoc_variant` ([`PpocVariant`]).

use candle_core::Tensor;
use serde::{Deserialize, Serialize};

use super::batch::{batch_len, clipped_surrogate, field, LossCoefs, LossError, LossOutput, Minibatch};
use super::dac::OPTION_ENT_COEF;
use super::normalize::normalize_adv;
use super::ppoc_shared_beta::shared_beta_loss;
use crate::model::OptionPolicy;

/// The authors' `beta_reg`: the margin by which an option must fall behind V_Ω before the
/// termination gradient pushes β(s, z) up.
pub const DELIBERATION_MARGIN: f64 = 0.01;

/// Which PPOC `--algo ppoc` trains (`options.ppoc_variant`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PpocVariant {
    /// The authors' final code: β(s, z) per option, z_t drawn at s_t before acting, GAE along
    /// the sampled options, this module's loss. The paper's PPOC rows come from it.
    #[default]
    Authors,
    /// This project's variant: one β(s), z_{t+1} drawn after acting, per-option GAE, the
    /// option-critic baseline for π_Ω ([`super::ppoc_shared_beta`]).
    SoapRl,
}

impl PpocVariant {
    /// The name as written in config files.
    pub fn as_str(self) -> &'static str {
        match self {
            PpocVariant::Authors => "authors",
            PpocVariant::SoapRl => "soap-rl",
        }
    }
}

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

/// The authors' PPOC terms on one minibatch.
pub struct PpocTerms {
    /// The sub-policy part (`ppo.loss` = L_pi + vf_coef·L_v − ent_coef·H), with the logged scalars.
    pub ppo: LossOutput,
    /// `L_omega = −mean(log π_Ω(z|s)·Â)`.
    pub option_policy: Tensor,
    /// `mean H(π_Ω(·|s))`.
    pub option_entropy: Tensor,
    /// `L_beta = mean(β(s, p)·(Q(s, p) − V_Ω(s) + DELIBERATION_MARGIN))`.
    pub termination: Tensor,
}

/// The parts of the authors' PPOC loss (see the module docs).
pub fn ppoc_terms(model: &OptionPolicy, mb: &Minibatch, c: &LossCoefs) -> Result<PpocTerms, LossError> {
    let part = taken_option_ppo(model, mb, c)?;
    let n = model.spec().n_options;
    let b = batch_len(mb)?;
    let prev = field(
        mb.prev_option.as_ref().ok_or(LossError::MissingPrevOption)?,
        "prev_option",
        &[b, n],
        model.dtype(),
    )?;
    let (log_omega, beta) = model.option_critic(&part.feats)?;
    let omega = log_omega.exp()?;
    let option_policy = part.taken(&log_omega)?.mul(&part.adv)?.mean_all()?.neg()?;
    let option_entropy = omega.mul(&log_omega)?.sum_keepdim(1)?.mean_all()?.neg()?;
    let switch_adv = part
        .values
        .mul(&prev.sub(&omega)?)?
        .sum_keepdim(1)?
        .affine(1.0, DELIBERATION_MARGIN)?;
    let termination = beta.mul(&prev)?.sum_keepdim(1)?.mul(&switch_adv)?.mean_all()?;
    Ok(PpocTerms {
        ppo: part.ppo,
        option_policy,
        option_entropy,
        termination,
    })
}

/// PPOC's loss on one minibatch: the authors' (`L` of the module docs) or, with
/// `options.ppoc_variant = "soap-rl"`, this project's variant.
pub fn ppoc_loss(model: &OptionPolicy, mb: &Minibatch, c: &LossCoefs) -> Result<LossOutput, LossError> {
    if c.ppoc_variant == PpocVariant::SoapRl {
        return shared_beta_loss(model, mb, c);
    }
    let terms = ppoc_terms(model, mb, c)?;
    let loss = terms
        .ppo
        .loss
        .add(&terms.termination)?
        .add(&terms.option_policy)?
        .sub(&terms.option_entropy.affine(OPTION_ENT_COEF, 0.0)?)?;
    Ok(LossOutput { loss, ..terms.ppo })
}
