//! The SOAP loss (paper eqs. 45-46, ARCHITECTURE.md, "The SOAP loss"), mean over samples:
//! `L_pi = − Σ_{z,z'} ζ[z]/α · min(G[z']·p_new[z,z'], G[z']·clip(p_new, (1−ε)p_old, (1+ε)p_old))`,
//! `L_v = Σ_z ζ[z]·(R[z] − V_new[z])²`, `L = L_pi + vf_coef·L_v − ent_coef·mean_z H(π_θ(·|s,z))`.
//!
//! `p = π_θ(a|s,z)·π_ψ(z'|s,a,z)` is the joint option policy; G is the GOA (normalised over all
//! (sample, z') entries when `norm_adv`). Clipping p_new in a band around p_old is PPO's ratio
//! clip expressed on probabilities, because the per-entry weight ζ/α already divides by the
//! behaviour mixture. With n = 1 (ζ = 1, π_ψ = 1, α = π_old) this is exactly PPO.

use crate::loss::batch::{field, LossCoefs, LossError, LossOutput, Minibatch};
use crate::loss::normalize::normalize_adv;
use crate::loss::option_fields::OptionFields;
use crate::model::OptionPolicy;

/// SOAP's clipped surrogate, option-weighted value loss and entropy bonus on one minibatch.
pub fn soap_loss(model: &OptionPolicy, mb: &Minibatch, c: &LossCoefs) -> Result<LossOutput, LossError> {
    let fields = OptionFields::read(model, mb)?;
    let (n, b) = (fields.n, fields.b);
    let goa = field(&mb.adv, "adv (GOA G)", &[b, n], model.dtype())?;

    let feats = model.features(&mb.obs)?;
    let (p_new, _log_pi, entropy) = model.joint(&feats, &mb.actions)?;
    let goa = if c.norm_adv { normalize_adv(&goa)? } else { goa };
    let goa = goa.unsqueeze(1)?; // (B, 1, n): indexed by z'
    let weight = fields.zeta.broadcast_div(&fields.alpha.unsqueeze(1)?)?.unsqueeze(2)?; // (B, n, 1): ζ[z]/α

    let eps = c.clip_coef;
    let clipped = p_new
        .maximum(&fields.p_old.affine(1.0 - eps, 0.0)?)?
        .minimum(&fields.p_old.affine(1.0 + eps, 0.0)?)?;
    let surr = p_new.broadcast_mul(&goa)?.minimum(&clipped.broadcast_mul(&goa)?)?;
    let policy_loss = surr.broadcast_mul(&weight)?.sum((1, 2))?.mean_all()?.neg()?;

    let values = model.values(&feats)?;
    let value_loss = fields
        .returns
        .sub(&values)?
        .sqr()?
        .mul(&fields.zeta)?
        .sum(1)?
        .mean_all()?;
    let entropy_mean = entropy.mean_all()?;

    // Mixture ratio per sample: Σ_z ζ[z] Σ_z' p_new[z,z'] / α = π_new(a|history) / π_old(a|history).
    let ratio = fields.mixture_ratio(&p_new)?;
    LossOutput::combine(&policy_loss, &value_loss, &entropy_mean, c, &ratio, None)
}
