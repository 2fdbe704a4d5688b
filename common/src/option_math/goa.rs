//! The generalised option advantage, GOA (paper eq. 43, ARCHITECTURE.md, "The generalised option advantage"), backward
//! over a chunk with Un_T = 0:
//!
//! ```text
//! G_t[z']  = Σ_z A_t[z] ζ_t[z]  +  (1−done_t) · Un_{t+1}[z']
//! U_t[z]   = Σ_z' P_t[z,z'] · G_t[z'] / α_t
//! Un_t[z]  = U_t[z] − Σ_z ζ_t[z] U_t[z]
//! ```
//!
//! U_t is the coefficient of ∇ζ_t in the policy gradient, so G makes
//! `W_t[z,z'] = G_t[z'] ζ_t[z] / α_t` the exact gradient, through the ζ recursion, of the
//! surrogate `Σ_t c_t α_t(Θ)` with `c_t = Σ_z A_t[z] ζ_t[z] / α_t` held constant (the paper's
//! analytic temporal back-propagation). The centring in Un is the "normalisation of the option
//! advantages in every back-propagation step". Propagation is truncated at chunk ends.
use num_traits::Float;

use super::stream::{assert_len, StreamInputs};

/// GOA backward (paper eq. 43): writes G (T×n, indexed by z'), given α (T) and the SOAP
/// advantages A (T×n).
///
/// Allocation-free: Un_{t+1} is parked in row t of `g` until G_t overwrites it in place.
///
/// # Panics
/// If `inp` fails [`StreamInputs::validate`], `alpha` is not of length T or `adv`, `g` not T×n.
pub fn goa<F: Float>(inp: &StreamInputs<F>, alpha: &[F], adv: &[F], g: &mut [F]) {
    inp.assert_valid();
    let n = inp.n;
    let t_len = inp.len();
    assert_len("alpha", "T", t_len, alpha.len());
    assert_len("adv", "T×n", t_len * n, adv.len());
    assert_len("g", "T×n", t_len * n, g.len());
    if t_len == 0 {
        return;
    }
    // Invariant: entering step t, row t of `g` holds Un_{t+1} (Un_T = 0).
    g[(t_len - 1) * n..].iter_mut().for_each(|x| *x = F::zero());
    for t in (0..t_len).rev() {
        let row = t * n;
        let zeta_t = &inp.zeta[row..row + n];
        let expected_adv = adv[row..row + n]
            .iter()
            .zip(zeta_t)
            .fold(F::zero(), |acc, (&a, &w)| acc + a * w);
        let (before, from_t) = g.split_at_mut(row);
        let g_t = &mut from_t[..n];
        if inp.done[t] {
            g_t.iter_mut().for_each(|x| *x = expected_adv);
        } else {
            g_t.iter_mut().for_each(|x| *x = expected_adv + *x);
        }
        if t == 0 {
            break;
        }
        // U_t goes into row t−1, centred there into Un_t for the next (earlier) step.
        let u_t = &mut before[row - n..];
        let alpha_t = alpha[t];
        let mut mean = F::zero();
        for z in 0..n {
            let pi_a = inp.log_pi[row + z].exp();
            let mut u = F::zero();
            for (zn, &g_zn) in g_t.iter().enumerate() {
                u = u + inp.joint(pi_a, t, z, zn) * g_zn;
            }
            u = u / alpha_t;
            u_t[z] = u;
            mean = mean + zeta_t[z] * u;
        }
        u_t.iter_mut().for_each(|x| *x = *x - mean);
    }
}

#[cfg(test)]
mod tests {
    use super::super::option_gae::soap_gae;
    use super::super::test_support::RandomStream;
    use super::*;

    /// The surrogate Σ_t c_t α_t(p) with p the T×n×n joint probabilities taken as free
    /// parameters, ζ recomputed from ζ_0 by the recursion (with resets), c_t held fixed.
    fn surrogate(n: usize, zeta0: &[f64], p: &[f64], done: &[bool], c: &[f64]) -> f64 {
        let mut zeta = zeta0.to_vec();
        let mut total = 0.0;
        for t in 0..done.len() {
            let mut next = vec![0.0; n];
            for z in 0..n {
                for zn in 0..n {
                    next[zn] += zeta[z] * p[(t * n + z) * n + zn];
                }
            }
            let alpha: f64 = next.iter().sum();
            total += c[t] * alpha;
            zeta = if done[t] {
                vec![1.0 / n as f64; n]
            } else {
                next.iter().map(|x| x / alpha).collect()
            };
        }
        total
    }

    /// The paper's claim (eqs. 41-44), checked by central finite differences: ∂/∂P_t[z,z'] of the surrogate
    /// equals W_t[z,z'] = G_t[z'] ζ_t[z] / α_t.
    #[test]
    fn goa_is_the_gradient_of_the_surrogate() {
        for &(n, t_len, seed) in &[(3usize, 14usize, 21u64), (4, 10, 22), (2, 25, 23)] {
            let s = RandomStream::new(n, t_len, seed);
            let inp = s.inputs();
            let mut adv = vec![0.0; t_len * n];
            let (mut q, mut ret) = (vec![0.0; t_len * n * n], vec![0.0; t_len * n]);
            soap_gae(&inp, &mut adv, &mut q, &mut ret);
            let mut g = vec![0.0; t_len * n];
            goa(&inp, &s.alpha, &adv, &mut g);

            let c: Vec<f64> = (0..t_len)
                .map(|t| (0..n).map(|z| adv[t * n + z] * s.zeta[t * n + z]).sum::<f64>() / s.alpha[t])
                .collect();
            let mut p: Vec<f64> = (0..t_len * n * n).map(|k| s.log_pi[k / n].exp() * s.psi[k]).collect();
            let h = 1e-6;
            for t in 0..t_len {
                for z in 0..n {
                    for zn in 0..n {
                        let k = (t * n + z) * n + zn;
                        let base = p[k];
                        p[k] = base + h;
                        let up = surrogate(n, &s.zeta[..n], &p, &s.done, &c);
                        p[k] = base - h;
                        let down = surrogate(n, &s.zeta[..n], &p, &s.done, &c);
                        p[k] = base;
                        let numeric = (up - down) / (2.0 * h);
                        let w = g[t * n + zn] * s.zeta[t * n + z] / s.alpha[t];
                        assert!(
                            (numeric - w).abs() <= 1e-6 * w.abs().max(1.0),
                            "n={n} t={t} z={z} z'={zn}: finite difference {numeric} vs W {w}"
                        );
                    }
                }
            }
        }
    }

    /// With one option U_t = G_t, Un = 0 and so G = A: SOAP's n = 1 policy target is PPO's.
    #[test]
    fn one_option_goa_is_the_advantage() {
        let t_len = 100;
        let s = RandomStream::new(1, t_len, 24);
        let inp = s.inputs();
        let (mut adv, mut q, mut ret) = (vec![0.0; t_len], vec![0.0; t_len], vec![0.0; t_len]);
        soap_gae(&inp, &mut adv, &mut q, &mut ret);
        let mut g = vec![0.0; t_len];
        goa(&inp, &s.alpha, &adv, &mut g);
        for t in 0..t_len {
            assert!((g[t] - adv[t]).abs() <= 1e-12 * adv[t].abs().max(1.0), "t={t}");
        }
    }
}
