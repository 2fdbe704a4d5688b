//! The PPOEM loss (ARCHITECTURE.md, "The PPOEM loss"), mean over samples:
//! `L_pi = − Σ_{z,z'} J[z,z']·min(Q[z,z']·r, Q[z,z']·clip(r, 1−ε, 1+ε))` with `r = p_new/p_old`,
//! `L_v = Σ_z (Σ_z' J[z,z'])·(R[z] − V[z])²`, `L = L_pi + vf_coef·L_v − ent_coef·mean_z H`.
//!
//! J is the forward-backward posterior p(z_t, z_{t+1} | τ) and Q the per-transition advantage
//! (normalised over all (sample, z, z') entries when `norm_adv`); each option transition gets
//! its own PPO ratio.

use crate::loss::batch::{field, LossCoefs, LossError, LossOutput, Minibatch};
use crate::loss::normalize::normalize_adv;
use crate::loss::option_fields::OptionFields;
use crate::model::OptionPolicy;

/// PPOEM's posterior-weighted clipped surrogate, value loss and entropy bonus on one minibatch.
pub fn ppoem_loss(model: &OptionPolicy, mb: &Minibatch, c: &LossCoefs) -> Result<LossOutput, LossError> {
    let fields = OptionFields::read(model, mb)?;
    let (n, b) = (fields.n, fields.b);
    let dt = model.dtype();
    let q = field(&mb.adv, "adv (PPOEM Q)", &[b, n, n], dt)?;
    let joint_post = field(
        mb.joint.as_ref().ok_or(LossError::MissingJoint)?,
        "joint (PPOEM J)",
        &[b, n, n],
        dt,
    )?;

    let feats = model.features(&mb.obs)?;
    let (p_new, _log_pi, entropy) = model.joint(&feats, &mb.actions)?;
    let q = if c.norm_adv { normalize_adv(&q)? } else { q };

    let eps = c.clip_coef;
    let ratio = p_new.div(&fields.p_old)?;
    let clipped = ratio.clamp(1.0 - eps, 1.0 + eps)?;
    let surr = q.mul(&ratio)?.minimum(&q.mul(&clipped)?)?;
    let policy_loss = surr.mul(&joint_post)?.sum((1, 2))?.mean_all()?.neg()?;

    let values = model.values(&feats)?;
    let option_weight = joint_post.sum(2)?;
    let value_loss = fields
        .returns
        .sub(&values)?
        .sqr()?
        .mul(&option_weight)?
        .sum(1)?
        .mean_all()?;
    let entropy_mean = entropy.mean_all()?;

    let ratio = fields.mixture_ratio(&p_new)?;
    LossOutput::combine(&policy_loss, &value_loss, &entropy_mean, c, &ratio, None)
}
