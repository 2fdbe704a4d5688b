//! The PPOEM loss (ARCHITECTURE.md, "The PPOEM loss"), mean over samples:
//! `L_pi = − Σ_{z,z'} J[z,z']·min(Q[z,z']·r, Q[z,z']·clip(r, 1−ε, 1+ε))` with `r = p_new/p_old`,
//! `L_v = Σ_z (Σ_z' J[z,z'])·(R[z] − V[z])²`, `L = L_pi + vf_coef·L_v − ent_coef·mean_z H`.
//!
//! J is the forward-backward posterior p(z_t, z_{t+1} | τ) and Q the per-transition advantage
//! (normalised over all (sample, z, z') entries when `norm_adv`); each option transition gets
//! its own PPO ratio.

use crate::algo::soap::loss::mixture_ratio;
use crate::loss::batch::{batch_len, field, LossCoefs, LossError, LossOutput, Minibatch};
use crate::loss::normalize::normalize_adv;
use crate::model::OptionPolicy;

/// PPOEM's posterior-weighted clipped surrogate, value loss and entropy bonus on one minibatch.
pub fn ppoem_loss(model: &OptionPolicy, mb: &Minibatch, c: &LossCoefs) -> Result<LossOutput, LossError> {
    let n = model.spec().n_options;
    let b = batch_len(mb)?;
    let dt = model.dtype();
    let zeta = field(&mb.zeta, "zeta", &[b, n], dt)?;
    let alpha = field(&mb.alpha, "alpha", &[b], dt)?;
    let log_pi_old = field(&mb.log_pi_old, "log_pi_old", &[b, n], dt)?;
    let psi_old = field(&mb.psi_old, "psi_old", &[b, n, n], dt)?;
    let returns = field(&mb.returns, "returns", &[b, n], dt)?;
    let q = field(&mb.adv, "adv (PPOEM Q)", &[b, n, n], dt)?;
    let joint_post = field(
        mb.joint.as_ref().ok_or(LossError::MissingJoint)?,
        "joint (PPOEM J)",
        &[b, n, n],
        dt,
    )?;

    let feats = model.features(&mb.obs)?;
    let (p_new, _log_pi, entropy) = model.joint(&feats, &mb.actions)?;
    let p_old = psi_old.broadcast_mul(&log_pi_old.exp()?.unsqueeze(2)?)?;
    let q = if c.norm_adv { normalize_adv(&q)? } else { q };

    let eps = c.clip_coef;
    let ratio = p_new.div(&p_old)?;
    let clipped = ratio.clamp(1.0 - eps, 1.0 + eps)?;
    let surr = q.mul(&ratio)?.minimum(&q.mul(&clipped)?)?;
    let policy_loss = surr.mul(&joint_post)?.sum((1, 2))?.mean_all()?.neg()?;

    let values = model.values(&feats)?;
    let option_weight = joint_post.sum(2)?;
    let value_loss = returns.sub(&values)?.sqr()?.mul(&option_weight)?.sum(1)?.mean_all()?;
    let entropy_mean = entropy.mean_all()?;

    let ratio = mixture_ratio(&p_new, &zeta, &alpha)?;
    LossOutput::combine(&policy_loss, &value_loss, &entropy_mean, c, &ratio, None)
}
