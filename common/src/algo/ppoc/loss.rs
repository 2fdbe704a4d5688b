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
//! This project's variant is in [`super::shared_beta`], chosen by
//! `options.ppoc_variant` ([`PpocVariant`]).

use candle_core::Tensor;

use super::shared_beta::shared_beta_loss;
use super::taken_option::taken_option_ppo;
use crate::algo::dac::loss::OPTION_ENT_COEF;
use crate::loss::batch::{batch_len, field, LossCoefs, LossError, LossOutput, Minibatch};
use crate::loss::ppoc_variant::PpocVariant;
use crate::model::OptionPolicy;

/// The authors' `beta_reg`: the margin by which an option must fall behind V_Ω before the
/// termination gradient pushes β(s, z) up.
pub const DELIBERATION_MARGIN: f64 = 0.01;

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
