//! Sampling actions from the option policy (ARCHITECTURE.md, "Sampling").
//!
//! Discrete: a ~ Σ_z ζ(z) π_θ(a | s, z), the mixture, so the option is never committed to.
//! Continuous: z ~ ζ, then a ~ N(μ_z(s), σ_z²). In both cases the per-option log-probabilities
//! log π_θ(a | s, z) of the taken action are what the actor records.

use rand::Rng;
use rand_distr::StandardNormal;

/// ln(2π)/2, the Gaussian log-density constant per dimension.
pub const HALF_LN_2PI: f32 = 0.918_938_5;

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

/// ARCHITECTURE.md, "Sampling" for continuous actions: `z ~ ζ`, then `a = μ_z + σ_z·ε` with ε ~ N(0, I), written
/// to `action` (dim); `means` and `log_std` are n×dim. Returns z. The action is the unclipped
/// sample: the env gets it clipped to the space bounds, the log-probabilities use it as is.
pub fn sample_option_gaussian<R: Rng>(
    zeta: &[f32],
    means: &[f32],
    log_std: &[f32],
    rng: &mut R,
    action: &mut [f32],
) -> usize {
    let dim = action.len();
    let z = sample_index(zeta, rng.random::<f64>());
    for (d, a) in action.iter_mut().enumerate() {
        let eps: f32 = rng.sample(StandardNormal);
        *a = means[z * dim + d] + log_std[z * dim + d].exp() * eps;
    }
    z
}

/// Index of the largest value (the first of equals): the deterministic pick of `learner eval`.
pub(crate) fn argmax(values: &[f32]) -> usize {
    values
        .iter()
        .enumerate()
        .fold(0, |best, (i, &v)| if v > values[best] { i } else { best })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// The option-then-Gaussian sampler draws from the mixture Σ_z ζ_z N(μ_z, σ_z²): option
    /// frequencies are ζ, the first two moments are the mixture's closed forms
    /// E[a] = Σ ζ_z μ_z and E[a²] = Σ ζ_z (σ_z² + μ_z²), and the histogram follows the
    /// closed-form mixture density.
    #[test]
    fn option_gaussian_sampling_follows_the_mixture() {
        let zeta = [0.2f32, 0.5, 0.3];
        // n = 3 options × dim = 2.
        let means = [-2.0f32, 0.5, 0.0, 0.0, 3.0, -1.0];
        let log_std = [0.0f32, -1.0, -0.5, 0.3, 0.2, 0.0];
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let samples = 200_000;
        let mut counts = [0usize; 3];
        let mut m1 = [0.0f64; 2];
        let mut m2 = [0.0f64; 2];
        let (lo, width, bins) = (-6.0f64, 0.5f64, 20usize);
        let mut hist = vec![0usize; bins];
        let mut a = [0.0f32; 2];
        for _ in 0..samples {
            let z = sample_option_gaussian(&zeta, &means, &log_std, &mut rng, &mut a);
            counts[z] += 1;
            for d in 0..2 {
                m1[d] += a[d] as f64;
                m2[d] += (a[d] as f64).powi(2);
            }
            let bin = ((a[0] as f64 - lo) / width).floor();
            if (0.0..bins as f64).contains(&bin) {
                hist[bin as usize] += 1;
            }
        }
        let n = samples as f64;
        for z in 0..3 {
            let freq = counts[z] as f64 / n;
            assert!((freq - zeta[z] as f64).abs() < 4e-3, "option {z}: {freq}");
        }
        for d in 0..2 {
            let (mut e1, mut e2) = (0.0f64, 0.0f64);
            for z in 0..3 {
                let (mu, sigma) = (means[z * 2 + d] as f64, (log_std[z * 2 + d] as f64).exp());
                e1 += zeta[z] as f64 * mu;
                e2 += zeta[z] as f64 * (sigma * sigma + mu * mu);
            }
            assert!((m1[d] / n - e1).abs() < 0.02, "E[a_{d}] {} vs {e1}", m1[d] / n);
            assert!((m2[d] / n - e2).abs() < 0.05, "E[a_{d}²] {} vs {e2}", m2[d] / n);
        }
        // Mixture density of a_0 integrated over each bin (Simpson's rule).
        let density = |x: f64| -> f64 {
            (0..3)
                .map(|z| {
                    let (mu, ls) = (means[z * 2] as f64, log_std[z * 2] as f64);
                    let lp = gaussian_log_prob(&[x as f32], &[mu as f32], &[ls as f32]) as f64;
                    zeta[z] as f64 * lp.exp()
                })
                .sum()
        };
        for (b, &count) in hist.iter().enumerate() {
            let (x0, x1) = (lo + b as f64 * width, lo + (b + 1) as f64 * width);
            let p = (x1 - x0) / 6.0 * (density(x0) + 4.0 * density(0.5 * (x0 + x1)) + density(x1));
            let sd = (p * (1.0 - p) / n).sqrt();
            let got = count as f64 / n;
            assert!((got - p).abs() < 5.0 * sd + 1e-4, "bin {b}: {got} vs {p}");
        }
    }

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
