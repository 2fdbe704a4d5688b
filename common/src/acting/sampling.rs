//! Sampling actions from the option policy (DESIGN §3).
//!
//! Discrete: a ~ Σ_z ζ(z) π_θ(a | s, z), the mixture, so the option is never committed to.
//! Continuous: z ~ ζ, then a ~ N(μ_z(s), σ_z²). In both cases the per-option log-probabilities
//! log π_θ(a | s, z) of the taken action are what the actor records.

/// ln(2π)/2, the Gaussian log-density constant per dimension.
const HALF_LN_2PI: f32 = 0.918_938_5;

/// Index drawn from unnormalised non-negative weights with a uniform `u ∈ [0, 1)`.
/// Falls back to the last positive weight when rounding leaves `u·Σw` past the running sum.
pub fn sample_index(weights: &[f32], u: f64) -> usize {
    let total: f64 = weights.iter().map(|&w| w as f64).sum();
    let target = u * total;
    let mut acc = 0.0f64;
    let mut last_positive = 0;
    for (i, &w) in weights.iter().enumerate() {
        if w > 0.0 {
            last_positive = i;
        }
        acc += w as f64;
        if target < acc {
            return i;
        }
    }
    last_positive
}

/// The mixture Σ_z ζ(z) π(a | z) from per-option log-probs `log_pi` (n×A), written to `out` (A).
pub fn mixture(zeta: &[f32], log_pi: &[f32], out: &mut [f32]) {
    let a_len = out.len();
    out.fill(0.0);
    for (z, &w) in zeta.iter().enumerate() {
        for (o, &lp) in out.iter_mut().zip(&log_pi[z * a_len..(z + 1) * a_len]) {
            *o += w * lp.exp();
        }
    }
}

/// log N(a; μ, diag σ²) summed over dimensions, with σ = exp(log_std).
pub fn gaussian_log_prob(action: &[f32], mean: &[f32], log_std: &[f32]) -> f32 {
    action
        .iter()
        .zip(mean)
        .zip(log_std)
        .map(|((&a, &m), &ls)| {
            let x = (a - m) * (-ls).exp();
            -0.5 * x * x - ls - HALF_LN_2PI
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_follows_weights() {
        let w = [0.0, 1.0, 3.0];
        assert_eq!(sample_index(&w, 0.0), 1);
        assert_eq!(sample_index(&w, 0.24), 1);
        assert_eq!(sample_index(&w, 0.26), 2);
        assert_eq!(sample_index(&w, 0.999_999_9), 2);
    }

    #[test]
    fn mixture_weights_options() {
        let zeta = [0.25, 0.75];
        let log_pi = [0.5f32.ln(), 0.5f32.ln(), 1e-30f32.ln(), 1.0f32.ln()];
        let mut out = [0.0; 2];
        mixture(&zeta, &log_pi, &mut out);
        assert!((out[0] - 0.125).abs() < 1e-6 && (out[1] - 0.875).abs() < 1e-6);
    }

    #[test]
    fn gaussian_matches_closed_form() {
        // N(0.5; 0, 1) in 1-d: −0.125 − ln√(2π).
        let lp = gaussian_log_prob(&[0.5], &[0.0], &[0.0]);
        assert!((lp - (-0.125 - HALF_LN_2PI)).abs() < 1e-6);
        // σ = e: density scales by 1/e and the exponent by 1/e².
        let lp = gaussian_log_prob(&[1.0], &[0.0], &[1.0]);
        let want = -0.5 * (-2.0f32).exp() - 1.0 - HALF_LN_2PI;
        assert!((lp - want).abs() < 1e-6);
    }
}
