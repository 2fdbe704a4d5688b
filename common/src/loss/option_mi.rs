//! The option-information bonus `options.option_mi_coef` (ARCHITECTURE.md §14.3), an addition to
//! the paper's SOAP and PPOEM losses that is off (0) by default:
//! `L −= c_I · mean_t I_ζ(a; z | s_t)`, with
//! `I_ζ(a; z | s) = H(Σ_z ζ[z]·π_θ(·|s,z)) − Σ_z ζ[z]·H(π_θ(·|s,z))`,
//! the information the action carries about the option under the recorded belief ζ_t: the
//! generalised Jensen–Shannon divergence of the sub-policies, weighted by ζ_t.
//!
//! Why: in eq. 19 the action is the evidence that moves the belief (ζ_{t+1} ∝ Σ_z ζ_t[z]·π_θ(a|s,z)·π_ψ),
//! and on the corridor the decision cell looks like every other corridor cell, so an option's
//! corridor action is its answer. The seeds that never find the memory are the ones whose
//! sub-policies all collapse onto the same corridor action before the memory forms: the common
//! part of the GOA (eq. 43, Σ_z A[z]·ζ[z]) moves every option alike, and once they agree no
//! routing of the cue into an option changes the outcome, so the GOA gives the transition
//! nothing to learn from. The bonus keeps the options telling different answers apart while the
//! belief is uncertain. It vanishes where ζ_t is one-hot (then I_ζ = 0 and so is its gradient),
//! so it does not pull on a policy whose belief has settled. Discrete actions only: the entropy
//! of a Gaussian mixture has no closed form.

use candle_core::{Tensor, D};

use super::batch::{LossCoefs, LossError, LossOutput};
use crate::model::OptionPolicy;

/// `mean_t I_ζ(a; z | s_t)` over the minibatch for the current sub-policies at `feats` and the
/// recorded ζ_t (B × n), with gradient through π_θ.
pub(crate) fn option_information(model: &OptionPolicy, feats: &Tensor, zeta: &Tensor) -> candle_core::Result<Tensor> {
    let log_pi = model.action_dist(feats)?; // (B, n, |A|) log-softmax
    let pi = log_pi.exp()?;
    let mixture = pi.broadcast_mul(&zeta.unsqueeze(2)?)?.sum(1)?; // (B, |A|)
    let mixture_entropy = mixture.mul(&mixture.clamp(1e-30, 1.0)?.log()?)?.sum(D::Minus1)?.neg()?;
    let option_entropy = pi.mul(&log_pi)?.sum(D::Minus1)?.neg()?; // (B, n)
    mixture_entropy.sub(&option_entropy.mul(zeta)?.sum(1)?)?.mean_all()
}

/// `out` with `c.option_mi_coef · mean_t I_ζ` subtracted from its loss; unchanged (the same
/// graph, bit for bit) when the coefficient is 0, the default.
pub(crate) fn with_option_information(
    out: LossOutput,
    model: &OptionPolicy,
    feats: &Tensor,
    zeta: &Tensor,
    c: &LossCoefs,
) -> Result<LossOutput, LossError> {
    if c.option_mi_coef == 0.0 {
        return Ok(out);
    }
    if !matches!(model.spec().action_kind(), crate::model::ActionKind::Discrete(_)) {
        return Err(LossError::Unsupported(
            "options.option_mi_coef needs discrete actions (a Gaussian mixture has no closed-form entropy)",
        ));
    }
    let bonus = option_information(model, feats, zeta)?.affine(c.option_mi_coef, 0.0)?;
    Ok(LossOutput {
        loss: out.loss.sub(&bonus)?,
        ..out
    })
}
