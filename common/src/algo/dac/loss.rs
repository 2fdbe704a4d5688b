//! The DAC loss (Zhang & Whiteson 2019 as the authors' `dac/ppo.py` trains it; docs/comparison-algorithms.md,
//! "The option-critic losses"): PPO in the low MDP and PPO in the high MDP on the same minibatch, mean over samples.
//!
//! With z = z_t (ζ one-hot), p = z_{t−1} (one-hot, zeros at an episode start), the high policy
//! `π_H(·|s, p) = (1 − b)·p + b·π_Ω(·|s)` with `b = Σ_z p[z]·β(s, z) + (1 − Σ_z p[z])` (b = 1 at a
//! start, the authors' forced switch), Ψ_old the behaviour H (so π_H,old = row p of Ψ_old):
//!
//! ```text
//! low:   r_L = π(a|s,z)/π_old(a|s,z),  L_L = −min(Â_L·r_L, Â_L·clip(r_L)),  V_L = (R_L − V(s,z))²
//! high:  r_H = (π_H(z|s,p) + 1e−8)/(π_H,old(z|s,p) + 1e−8),  L_H = −min(Â_H·r_H, Â_H·clip(r_H)),
//!        V_H = (R_H − Σ_z' π_H,old(z'|s,p)·V(s,z'))²
//! L = L_L + vf_coef·V_L − ent_coef·H(π(·|s,z)) + L_H + vf_coef·V_H − 0.01·H(π_H(·|s,p))
//! ```
//!
//! Â_L, Â_H are normalised separately over the minibatch when `norm_adv` (the authors' `_calc_loss`
//! per MDP); 0.01 is their `option_ent_coef` default. With n = 1, π_H ≡ 1: r_H ≡ 1 with zero
//! gradient and the low part is exactly PPO's loss.

use candle_core::{Tensor, D};

use crate::loss::batch::{batch_len, clipped_surrogate, field, LossCoefs, LossError, LossOutput, Minibatch};
use crate::loss::normalize::normalize_adv;
use crate::model::OptionPolicy;

/// The authors' `option_ent_coef` default: the weight of the high policy's entropy bonus.
pub const OPTION_ENT_COEF: f64 = 0.01;
/// Added to π_H before its logarithm, as the authors do.
const LOG_EPS: f64 = 1e-8;

/// DAC's two PPO objectives on one minibatch.
pub struct DacTerms {
    /// The low MDP (`loss` = L_L + vf_coef·V_L − ent_coef·H), with the logged scalars.
    pub low: LossOutput,
    /// The high MDP: L_H + vf_coef·V_H − OPTION_ENT_COEF·H(π_H).
    pub high: Tensor,
    /// L_H alone (its clipped surrogate).
    pub high_policy: Tensor,
}

/// Both MDPs' terms (see the module docs).
pub fn dac_terms(model: &OptionPolicy, mb: &Minibatch, c: &LossCoefs) -> Result<DacTerms, LossError> {
    let n = model.spec().n_options;
    let b = batch_len(mb)?;
    let dt = model.dtype();
    let zeta = field(&mb.zeta, "zeta (one-hot option)", &[b, n], dt)?;
    let prev = field(
        mb.prev_option.as_ref().ok_or(LossError::MissingPrevOption)?,
        "prev_option",
        &[b, n],
        dt,
    )?;
    let log_pi_old = field(&mb.log_pi_old, "log_pi_old", &[b, n], dt)?;
    let psi_old = field(&mb.psi_old, "psi_old (behaviour H)", &[b, n, n], dt)?;
    let returns = field(&mb.returns, "returns (DAC R_L, R_H)", &[b, 2], dt)?;
    let adv = field(&mb.adv, "adv (DAC A_L, A_H)", &[b, 2], dt)?;
    let norm = |a: Tensor| if c.norm_adv { normalize_adv(&a) } else { Ok(a.detach()) };
    let (adv_low, adv_high) = (norm(adv.narrow(1, 0, 1)?)?, norm(adv.narrow(1, 1, 1)?)?);
    let (ret_low, ret_high) = (returns.narrow(1, 0, 1)?, returns.narrow(1, 1, 1)?);
    let taken = |t: &Tensor| t.mul(&zeta)?.sum_keepdim(1); // (B, 1): the entry of z_t
    let eps = c.clip_coef;

    let feats = model.features(&mb.obs)?;
    let (log_pi, entropy) = model.log_prob_entropy(&feats, &mb.actions)?;
    let log_ratio = taken(&log_pi)?.sub(&taken(&log_pi_old)?)?;
    let (policy_loss, ratio) = clipped_surrogate(&adv_low, &log_ratio, eps)?;
    let values = model.values(&feats)?;
    let value_loss = ret_low.sub(&taken(&values)?)?.sqr()?.mean_all()?;
    let entropy_mean = taken(&entropy)?.mean_all()?;

    // π_H: the new one from β and π_Ω, the behaviour one as row p of Ψ_old (row 0 at a start,
    // where every row is π_Ω).
    let (log_omega, beta) = model.option_critic(&feats)?;
    let start = prev.sum_keepdim(1)?.affine(-1.0, 1.0)?; // (B, 1): 1 at an episode start
    let switch = beta.mul(&prev)?.sum_keepdim(1)?.add(&start)?;
    let high_new = prev
        .broadcast_mul(&switch.affine(-1.0, 1.0)?)?
        .add(&log_omega.exp()?.broadcast_mul(&switch)?)?;
    let first = Tensor::ones((1, 1), dt, feats.device())?.pad_with_zeros(1, 0, n - 1)?;
    let row = prev.add(&start.broadcast_mul(&first)?)?.unsqueeze(1)?; // (B, 1, n)
    let high_old = row.matmul(&psi_old)?.squeeze(1)?; // (B, n)
    let log_h = |p: &Tensor| taken(p)?.affine(1.0, LOG_EPS)?.log();
    let high_log_ratio = log_h(&high_new)?.sub(&log_h(&high_old)?)?;
    let (high_policy, _) = clipped_surrogate(&adv_high, &high_log_ratio, eps)?;
    let high_value = high_old.mul(&values)?.sum_keepdim(1)?;
    let high_value_loss = ret_high.sub(&high_value)?.sqr()?.mean_all()?;
    let high_entropy = high_new
        .mul(&high_new.affine(1.0, LOG_EPS)?.log()?)?
        .sum(D::Minus1)?
        .mean_all()?
        .neg()?;
    let high = high_policy
        .add(&high_value_loss.affine(c.vf_coef, 0.0)?)?
        .sub(&high_entropy.affine(OPTION_ENT_COEF, 0.0)?)?;

    Ok(DacTerms {
        low: LossOutput::combine(&policy_loss, &value_loss, &entropy_mean, c, &ratio, Some(&log_ratio))?,
        high,
        high_policy,
    })
}

/// DAC's loss: the low-MDP PPO loss plus the high-MDP one (the logged scalars are the low MDP's).
pub fn dac_loss(model: &OptionPolicy, mb: &Minibatch, c: &LossCoefs) -> Result<LossOutput, LossError> {
    let terms = dac_terms(model, mb, c)?;
    let loss = terms.low.loss.add(&terms.high)?;
    Ok(LossOutput { loss, ..terms.low })
}
