//! Per-option GAE (paper eqs. 37-39; 28-29 for PPOEM; ARCHITECTURE.md, "SOAP's per-option GAE"), backward over a chunk
//! with A_T = 0:
//!
//! ```text
//! Q_t[z,z'] = r_t + γ·Vnext_t[z'] + γλ(1−done_t)·A_{t+1}[z'] − V_t[z]
//! A_t[z]    = Σ_z' W_t[z,z'] · Q_t[z,z']
//! R_t[z]    = A_t[z] + V_t[z]                                  (value target)
//! ```
//!
//! The option-transition weights W are Ψ_t for SOAP and the posterior C_t for PPOEM, which is
//! the only difference between the two algorithms' advantages. A_{t+1} is taken as 0 at
//! t = T−1 (propagation is truncated at chunk ends; Vnext carries the bootstrap there).
//! With n = 1 and W = 1 this is exactly standard GAE.
use num_traits::Float;

use super::stream::{assert_len, StreamInputs};

/// Per-option GAE with option-transition weights `weights` (T×n×n): Ψ for SOAP, C for PPOEM.
/// Writes A (T×n), Q (T×n×n), R (T×n).
///
/// # Panics
/// If `inp` fails [`StreamInputs::validate`], or `weights`, `q` are not T×n×n or `adv`,
/// `returns` not T×n.
pub fn option_gae<F: Float>(inp: &StreamInputs<F>, weights: &[F], adv: &mut [F], q: &mut [F], returns: &mut [F]) {
    inp.assert_valid();
    let n = inp.n;
    let t_len = inp.len();
    assert_len("weights", "T×n×n", t_len * n * n, weights.len());
    assert_len("adv", "T×n", t_len * n, adv.len());
    assert_len("q", "T×n×n", t_len * n * n, q.len());
    assert_len("returns", "T×n", t_len * n, returns.len());
    let gamma = inp.gamma;
    let gamma_lambda = inp.gamma * inp.gae_lambda;
    for t in (0..t_len).rev() {
        // (1 − done_t)·A_{t+1} is dropped by a branch, not a multiply, so a non-finite A_{t+1}
        // of the next episode cannot leak into this one.
        let carry = t + 1 < t_len && !inp.done[t];
        let r = inp.reward[t];
        for z in 0..n {
            let v = inp.value[t * n + z];
            let mut a = F::zero();
            for zn in 0..n {
                let mut qv = r + gamma * inp.value_next[t * n + zn];
                if carry {
                    qv = qv + gamma_lambda * adv[(t + 1) * n + zn];
                }
                qv = qv - v;
                let k = (t * n + z) * n + zn;
                q[k] = qv;
                a = a + weights[k] * qv;
            }
            adv[t * n + z] = a;
            returns[t * n + z] = a + v;
        }
    }
}

/// SOAP GAE: [`option_gae`] with Ψ (`inp.psi`) as the option-transition weights.
///
/// # Panics
/// As [`option_gae`].
pub fn soap_gae<F: Float>(inp: &StreamInputs<F>, adv: &mut [F], q: &mut [F], returns: &mut [F]) {
    option_gae(inp, inp.psi, adv, q, returns);
}

#[cfg(test)]
mod tests {
    use super::super::test_support::RandomStream;
    use super::*;

    /// Textbook GAE (CleanRL form with a per-step bootstrap value), written without options.
    fn scalar_gae(gamma: f64, lam: f64, r: &[f64], v: &[f64], v_next: &[f64], done: &[bool]) -> Vec<f64> {
        let mut adv = vec![0.0; r.len()];
        let mut last = 0.0;
        for t in (0..r.len()).rev() {
            let not_done = if done[t] { 0.0 } else { 1.0 };
            let delta = r[t] + gamma * v_next[t] - v[t];
            last = delta + gamma * lam * not_done * last;
            adv[t] = last;
        }
        adv
    }

    /// With one option (Ψ = 1) SOAP's per-option GAE is standard GAE, A_t = Q_t and R = A + V.
    #[test]
    fn one_option_is_standard_gae() {
        let t_len = 400;
        let s = RandomStream::new(1, t_len, 11);
        assert!(s.done.iter().any(|&d| d));
        let inp = s.inputs();
        let (mut adv, mut q, mut ret) = (vec![0.0; t_len], vec![0.0; t_len], vec![0.0; t_len]);
        soap_gae(&inp, &mut adv, &mut q, &mut ret);
        let expect = scalar_gae(inp.gamma, inp.gae_lambda, &s.reward, &s.value, &s.value_next, &s.done);
        for t in 0..t_len {
            let tol = 1e-12 * expect[t].abs().max(1.0);
            assert!((adv[t] - expect[t]).abs() <= tol, "t={t}: {} vs {}", adv[t], expect[t]);
            assert!((q[t] - expect[t]).abs() <= tol, "t={t}");
            assert!((ret[t] - (expect[t] + s.value[t])).abs() <= tol, "t={t}");
        }
    }

    /// Weights of a point mass on z' = z collapse the recursion to n independent scalar GAEs,
    /// each bootstrapping from its own option's Vnext and A_{t+1}.
    #[test]
    fn identity_weights_give_independent_per_option_gae() {
        let (n, t_len) = (3, 200);
        let s = RandomStream::new(n, t_len, 12);
        let inp = s.inputs();
        let mut eye = vec![0.0; t_len * n * n];
        for t in 0..t_len {
            for z in 0..n {
                eye[(t * n + z) * n + z] = 1.0;
            }
        }
        let (mut adv, mut q, mut ret) = (vec![0.0; t_len * n], vec![0.0; t_len * n * n], vec![0.0; t_len * n]);
        option_gae(&inp, &eye, &mut adv, &mut q, &mut ret);
        for z in 0..n {
            let col = |x: &[f64]| (0..t_len).map(|t| x[t * n + z]).collect::<Vec<_>>();
            let expect = scalar_gae(
                inp.gamma,
                inp.gae_lambda,
                &s.reward,
                &col(&s.value),
                &col(&s.value_next),
                &s.done,
            );
            for t in 0..t_len {
                assert!((adv[t * n + z] - expect[t]).abs() <= 1e-12 * expect[t].abs().max(1.0));
            }
        }
    }
}
