//! The option-belief entropy term `options.zeta_entropy_coef` (ARCHITECTURE.md §14.2), an
//! addition to the paper's SOAP and PPOEM losses that is off (0) by default:
//! `L += c_ζ · mean_t H(ζ_{t+1})`, with `ζ_{t+1}[z'] = Σ_z ζ_t[z]·p_new[z,z'] / Σ_{z,z'} ζ_t[z]·p_new[z,z']`.
//! c_ζ > 0 sharpens the belief, c_ζ < 0 spreads it.
//!
//! ζ_{t+1} is the causal forward of eq. 19 taken one step from the recorded ζ_t with the current
//! joint p = π_θ·π_ψ (eq. 17), so the term differentiates through this step only, as PPO's
//! entropy bonus does. Why it was tried: the corridor's misses are seeds whose options never come
//! to carry the cue. At initialisation the gate leaks (σ(−1) per step), ζ at the corridor's end is
//! near 1/n whatever the cue, and the GOA (eqs. 41–44) has little to carry back to the cue. A
//! sharp belief needs the options to be held or switched decisively, and at the cue, where
//! ζ_t = 1/n, only a decisive switch sharpens it.
//!
//! It did not help (§14.2: 3/10 at c_ζ = 0.01 and 0/10 at 0.1 where soap-robust alone solves
//! 10/10; −0.01 gave 4/10). The cheapest way to sharpen ζ_{t+1} is a switch onto an option
//! fixed by the current state, which erases the memory instead of keeping it, and the term is
//! not clipped, so over 20 epochs it moves the policy further than PPO's trust region lets the
//! surrogate. It stays as a documented toggle so the result can be re-run.

use candle_core::Tensor;

use super::batch::{LossCoefs, LossError, LossOutput};

/// `mean_t H(ζ_{t+1})` over the minibatch for the current joint `p_new` (B × n × n) and the
/// recorded ζ_t (B × n), with gradient through `p_new`. The 1e−8/n floor of π_ψ keeps every
/// entry of ζ_{t+1} positive, so the logarithm is finite.
pub(crate) fn next_zeta_entropy(p_new: &Tensor, zeta: &Tensor) -> candle_core::Result<Tensor> {
    let q = p_new.broadcast_mul(&zeta.unsqueeze(2)?)?.sum(1)?; // (B, n'): Σ_z ζ[z]·p[z,z']
    let next = q.broadcast_div(&q.sum_keepdim(1)?)?;
    next.mul(&next.log()?)?.sum(1)?.mean_all()?.neg()
}

/// `out` with `c.zeta_entropy_coef · mean_t H(ζ_{t+1})` added to its loss; unchanged (the same
/// graph, bit for bit) when the coefficient is 0, the default.
pub(crate) fn with_zeta_entropy(
    out: LossOutput,
    p_new: &Tensor,
    zeta: &Tensor,
    c: &LossCoefs,
) -> Result<LossOutput, LossError> {
    if c.zeta_entropy_coef == 0.0 {
        return Ok(out);
    }
    let term = next_zeta_entropy(p_new, zeta)?.affine(c.zeta_entropy_coef, 0.0)?;
    Ok(LossOutput {
        loss: out.loss.add(&term)?,
        ..out
    })
}
