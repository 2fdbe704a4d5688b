//! The PPOC loss (the authors' `ppoc/ppo.py`; ARCHITECTURE.md §12.5), mean over samples, with
//! z = z_t the recorded option (ζ one-hot), Â the advantage A_t[z_t] (normalised over the
//! minibatch when `norm_adv`) and `r = exp(log π_new(a|s,z) − log π_old(a|s,z))`:
//!
//! ```text
//! L_pi     = −min(Â·r, Â·clip(r, 1−ε, 1+ε))          PPO on the sub-policy of z
//! L_v      = (R[z] − V(s, z))²                        the taken option's value only
//! L_beta   = β(s)·Â                                   termination: switch less where z is good
//! L_omega  = −log π_Ω(z|s)·Â_Ω                        option policy, plain policy gradient
//! L        = L_pi + vf_coef·L_v − ent_coef·H(π(·|s,z)) + L_beta + L_omega
//! ```
//!
//! `Â_Ω`, the option policy's advantage, is set by `options.ppoc_baseline` ([`PpocBaseline`]):
//! - `state` (default): `A_Ω = Q_t[z_t] − V_Ω(s_t)` with `V_Ω(s) = Σ_z π_Ω(z|s)·V_old(s, z)`,
//!   the policy-over-options gradient of the option-critic (Bacon et al. 2017, Thm. 1 applied to
//!   π_Ω; Klissarov et al. 2017 for PPOC) with the λ-return `Q_t[z_t] = R_t[z_t]` as the estimate
//!   of Q_Ω(s, z). Scaled (not re-centred: V_Ω already centres it) to unit std over the
//!   minibatch when `norm_adv`, as Â is.
//! - `option`: `Â_Ω = Â`, as the authors' code has it. Its baseline is the chosen option's own
//!   value V(s, z_t), so once V has caught up its expectation is zero for every z: nothing says
//!   which option to pick. On corridor-l3 (8k steps, seeds 1–20) that left PPOC at 0.20 mean
//!   against 0.57 with `state` (ARCHITECTURE.md §12.7).
//!
//! `L_beta` is the option-critic termination gradient with the option's advantage at s_t and no
//! margin or deliberation cost: the authors' `switch_loss = (switch_prob * advantages).mean()`
//! has none, so neither has this. As in their code, β and π_Ω are evaluated at s_t (without the
//! forced switch of an episode start) although z_t was drawn at s_{t−1}. With n = 1, π_Ω ≡ 1
//! (`L_omega` ≡ 0 with zero gradient) and `L_pi + L_v − H` is exactly PPO's loss; `L_beta` then
//! only reaches the `option.*` parameters.

use candle_core::Tensor;

use super::batch::{batch_len, clipped_surrogate, field, LossCoefs, LossError, LossOutput, Minibatch};
use super::normalize::{normalize_adv, scale_adv};
use crate::model::OptionPolicy;
use serde::{Deserialize, Serialize};

/// The baseline of PPOC's option-policy term (`options.ppoc_baseline`; see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PpocBaseline {
    /// `A_Ω = Q_t[z_t] − Σ_z π_Ω(z|s_t)·V_old(s_t, z)`: the option-critic's advantage of z_t.
    #[default]
    State,
    /// `Â = Q_t[z_t] − V_old(s_t, z_t)`, the authors' code.
    Option,
}

/// PPOC's terms on one minibatch: the PPO part on the taken option's sub-policy and value
/// (`ppo.loss` = L_pi + vf_coef·L_v − ent_coef·H), and the two option-critic terms.
pub struct PpocTerms {
    /// The sub-policy part, with the logged scalars.
    pub ppo: LossOutput,
    /// `L_beta = mean(β(s)·Â)`.
    pub termination: Tensor,
    /// `L_omega = −mean(log π_Ω(z|s)·Â_Ω)`.
    pub option_policy: Tensor,
}

/// The three parts of PPOC's loss (see the module docs).
pub fn ppoc_terms(model: &OptionPolicy, mb: &Minibatch, c: &LossCoefs) -> Result<PpocTerms, LossError> {
    let n = model.spec().n_options;
    let b = batch_len(mb)?;
    let dt = model.dtype();
    let zeta = field(&mb.zeta, "zeta (one-hot option)", &[b, n], dt)?;
    let log_pi_old = field(&mb.log_pi_old, "log_pi_old", &[b, n], dt)?;
    let returns = field(&mb.returns, "returns", &[b, n], dt)?;
    let values_old = field(&mb.values_old, "values_old", &[b, n], dt)?;
    let adv = field(&mb.adv, "adv (PPOC A)", &[b, n], dt)?;

    let feats = model.features(&mb.obs)?;
    let (log_pi, entropy) = model.log_prob_entropy(&feats, &mb.actions)?;
    let taken = |t: &Tensor| t.mul(&zeta)?.sum_keepdim(1); // (B, 1): the entry of z_t
    let adv = taken(&adv)?;
    let adv = if c.norm_adv { normalize_adv(&adv)? } else { adv.detach() };

    let eps = c.clip_coef;
    let log_ratio = taken(&log_pi)?.sub(&taken(&log_pi_old)?)?;
    let (policy_loss, ratio) = clipped_surrogate(&adv, &log_ratio, eps)?;
    let values = model.values(&feats)?;
    let value_loss = taken(&returns.sub(&values)?.sqr()?)?.mean_all()?;
    let entropy_mean = taken(&entropy)?.mean_all()?;

    let (log_omega, beta) = model.option_critic(&feats)?;
    let termination = beta.mul(&adv)?.mean_all()?;
    let option_adv = match c.ppoc_baseline {
        PpocBaseline::Option => adv,
        PpocBaseline::State => {
            let v_omega = log_omega.exp()?.mul(&values_old)?.sum_keepdim(1)?.detach();
            let a = taken(&returns)?.sub(&v_omega)?;
            if c.norm_adv {
                scale_adv(&a)?
            } else {
                a.detach()
            }
        }
    };
    let option_policy = taken(&log_omega)?.mul(&option_adv)?.mean_all()?.neg()?;

    Ok(PpocTerms {
        ppo: LossOutput::combine(&policy_loss, &value_loss, &entropy_mean, c, &ratio, Some(&log_ratio))?,
        termination,
        option_policy,
    })
}

/// PPOC's loss `L = L_pi + vf_coef·L_v − ent_coef·H + L_beta + L_omega` on one minibatch.
pub fn ppoc_loss(model: &OptionPolicy, mb: &Minibatch, c: &LossCoefs) -> Result<LossOutput, LossError> {
    let terms = ppoc_terms(model, mb, c)?;
    let loss = terms.ppo.loss.add(&terms.termination)?.add(&terms.option_policy)?;
    Ok(LossOutput { loss, ..terms.ppo })
}
