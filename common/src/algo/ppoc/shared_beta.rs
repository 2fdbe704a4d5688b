//! The loss of this project's PPOC variant (`options.ppoc_variant = "soap-rl"`; docs/comparison-algorithms.md,
//! "The option-critic losses"), mean over samples, with z = z_t the recorded option (ζ one-hot), Â the per-option
//! GAE advantage A_t[z_t] (normalised over the minibatch when `norm_adv`) and
//! `r = exp(log π_new(a|s,z) − log π_old(a|s,z))`:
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
//! - `option`: `Â_Ω = Â`, the option's own advantage (as the authors' PPOC uses it). Its
//!   baseline is the chosen option's own value V(s, z_t), so once V has caught up its
//!   expectation is zero for every z: nothing says which option to pick.
//!
//! `L_beta` is the termination gradient with the option's advantage at s_t and no margin or
//! deliberation cost (the form of the repository's first commit, `58e344a`). β and π_Ω are
//! evaluated at s_t (without the forced switch of an episode start) although z_t was drawn at
//! s_{t−1}. With n = 1, π_Ω ≡ 1 (`L_omega` ≡ 0 with zero gradient) and `L_pi + L_v − H` is
//! exactly PPO's loss; `L_beta` then only reaches the `option.*` parameters.

use candle_core::Tensor;

use super::taken_option::taken_option_ppo;
use crate::loss::batch::{batch_len, field, LossCoefs, LossError, LossOutput, Minibatch};
use crate::loss::normalize::scale_adv;
use crate::loss::ppoc_variant::PpocBaseline;
use crate::model::OptionPolicy;

/// The variant's terms on one minibatch: the PPO part on the taken option's sub-policy and value
/// (`ppo.loss` = L_pi + vf_coef·L_v − ent_coef·H), and the two option-critic terms.
pub struct SharedBetaTerms {
    /// The sub-policy part, with the logged scalars.
    pub ppo: LossOutput,
    /// `L_beta = mean(β(s)·Â)`.
    pub termination: Tensor,
    /// `L_omega = −mean(log π_Ω(z|s)·Â_Ω)`.
    pub option_policy: Tensor,
}

/// The three parts of the variant's loss (see the module docs).
pub fn shared_beta_terms(model: &OptionPolicy, mb: &Minibatch, c: &LossCoefs) -> Result<SharedBetaTerms, LossError> {
    let part = taken_option_ppo(model, mb, c)?;
    let n = model.spec().n_options;
    let b = batch_len(mb)?;
    let values_old = field(&mb.values_old, "values_old", &[b, n], model.dtype())?;
    let (log_omega, beta) = model.option_critic(&part.feats)?;
    let termination = beta.mul(&part.adv)?.mean_all()?;
    let option_adv = match c.ppoc_baseline {
        PpocBaseline::Option => part.adv.clone(),
        PpocBaseline::State => {
            let v_omega = log_omega.exp()?.mul(&values_old)?.sum_keepdim(1)?.detach();
            let a = part.taken(&part.returns)?.sub(&v_omega)?;
            if c.norm_adv {
                scale_adv(&a)?
            } else {
                a.detach()
            }
        }
    };
    let option_policy = part.taken(&log_omega)?.mul(&option_adv)?.mean_all()?.neg()?;
    Ok(SharedBetaTerms {
        ppo: part.ppo,
        termination,
        option_policy,
    })
}

/// The variant's loss `L = L_pi + vf_coef·L_v − ent_coef·H + L_beta + L_omega` on one minibatch.
pub fn shared_beta_loss(model: &OptionPolicy, mb: &Minibatch, c: &LossCoefs) -> Result<LossOutput, LossError> {
    let terms = shared_beta_terms(model, mb, c)?;
    let loss = terms.ppo.loss.add(&terms.termination)?.add(&terms.option_policy)?;
    Ok(LossOutput { loss, ..terms.ppo })
}
