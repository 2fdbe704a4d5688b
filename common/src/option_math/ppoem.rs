//! The PPOEM forward-backward posterior (paper eqs. 20, 26, 30; ARCHITECTURE.md, "The PPOEM posterior"), backward over
//! a chunk:
//!
//! ```text
//! B_t[z']    = 1 if done_t else β_{t+1}[z']        (β_T = 1: B at the chunk end is 1)
//! β_t[z]     = Σ_z' P_t[z,z'] B_t[z'] / α_t
//! J_t[z,z']  = ζ_t[z] P_t[z,z'] B_t[z'] / α_t      (= p(z_t, z_t+1 | τ), sums to 1)
//! C_t[z,z']  = J_t[z,z'] / Σ_z'' J_t[z,z'']        (= p(z_t+1 | z_t, τ))
//! ```
//!
//! β is the scaled backward message of the Baum-Welch algorithm: dividing by the causal α_t at
//! every step is what keeps it from vanishing exponentially (the "scaling factor problem").
//! C is computed in the algebraically equal form `Ψ_t[z,z'] B_t[z'] / Σ_z'' Ψ_t[z,z''] B_t[z'']`
//! (the factor `ζ_t[z] π_θ(a_t|s_t,z)/α_t` cancels), so an option with `ζ_t[z] = 0` still gets a
//! well-defined conditional instead of 0/0.
use num_traits::Float;

use super::stream::{assert_len, StreamInputs};

/// PPOEM forward-backward posterior: writes B (= ppoem_beta_next, T×n), J (T×n×n), C (T×n×n).
///
/// Allocation-free: β_{t+1} is parked in row t of `beta_next`, which is exactly B_t unless the
/// episode ended at t.
///
/// # Panics
/// If `inp` fails [`StreamInputs::validate`], `alpha` is not of length T, `beta_next` not T×n
/// or `joint`, `cond` not T×n×n.
pub fn ppoem_posterior<F: Float>(
    inp: &StreamInputs<F>,
    alpha: &[F],
    beta_next: &mut [F],
    joint: &mut [F],
    cond: &mut [F],
) {
    inp.assert_valid();
    let n = inp.n;
    let t_len = inp.len();
    assert_len("alpha", "T", t_len, alpha.len());
    assert_len("beta_next", "T×n", t_len * n, beta_next.len());
    assert_len("joint", "T×n×n", t_len * n * n, joint.len());
    assert_len("cond", "T×n×n", t_len * n * n, cond.len());
    if t_len == 0 {
        return;
    }
    // Invariant: entering step t, row t of `beta_next` holds β_{t+1} (β_T = 1).
    beta_next[(t_len - 1) * n..].iter_mut().for_each(|x| *x = F::one());
    for t in (0..t_len).rev() {
        let row = t * n;
        let (before, from_t) = beta_next.split_at_mut(row);
        let b_t = &mut from_t[..n];
        if inp.done[t] {
            b_t.iter_mut().for_each(|x| *x = F::one());
        }
        let alpha_t = alpha[t];
        for z in 0..n {
            let pi_a = inp.log_pi[row + z].exp();
            let scale = inp.zeta[row + z] / alpha_t;
            let psi_row = &inp.psi[(row + z) * n..(row + z + 1) * n];
            let mut psi_b_sum = F::zero();
            let mut beta = F::zero();
            for (zn, &b) in b_t.iter().enumerate() {
                let k = (row + z) * n + zn;
                let p_b = inp.joint(pi_a, t, z, zn) * b;
                joint[k] = scale * p_b;
                beta = beta + p_b;
                psi_b_sum = psi_b_sum + psi_row[zn] * b;
            }
            for (zn, &b) in b_t.iter().enumerate() {
                let k = (row + z) * n + zn;
                cond[k] = psi_row[zn] * b / psi_b_sum;
            }
            if t > 0 {
                // β_t[z], parked in row t−1 as that step's β_{t+1}.
                before[row - n + z] = beta / alpha_t;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::RandomStream;
    use super::*;

    fn posterior(s: &RandomStream) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let (n, t_len) = (s.n, s.reward.len());
        let mut b = vec![0.0; t_len * n];
        let (mut j, mut c) = (vec![0.0; t_len * n * n], vec![0.0; t_len * n * n]);
        ppoem_posterior(&s.inputs(), &s.alpha, &mut b, &mut j, &mut c);
        (b, j, c)
    }

    /// J_t is a joint distribution over (z_t, z_t+1) and every row of C_t a conditional one.
    #[test]
    fn joint_sums_to_one_per_step() {
        for &(n, t_len, seed) in &[(2usize, 300usize, 31u64), (4, 500, 32), (8, 200, 33)] {
            let s = RandomStream::new(n, t_len, seed);
            let (_, j, c) = posterior(&s);
            for t in 0..t_len {
                let block = &j[t * n * n..(t + 1) * n * n];
                let total: f64 = block.iter().sum();
                assert!((total - 1.0).abs() < 1e-10, "n={n} t={t}: ΣJ = {total}");
                assert!(block.iter().all(|&x| x >= 0.0));
                for z in 0..n {
                    let row: f64 = c[(t * n + z) * n..(t * n + z + 1) * n].iter().sum();
                    assert!((row - 1.0).abs() < 1e-12, "n={n} t={t} z={z}: ΣC = {row}");
                }
            }
        }
    }

    /// At the last step of the chunk (B = 1) the marginal Σ_z' J_t[z,z'] is the filtered
    /// posterior ζ_t[z]·π_θ(a_t|s_t,z)/α_t: Bayes on the last action only, nothing later known.
    #[test]
    fn last_step_posterior_is_the_filter() {
        let (n, t_len) = (4, 30);
        let s = RandomStream::new(n, t_len, 34);
        let (b, j, _) = posterior(&s);
        let last = t_len - 1;
        assert!(b[last * n..].iter().all(|&x| x == 1.0));
        for z in 0..n {
            let k = last * n + z;
            let m: f64 = j[k * n..(k + 1) * n].iter().sum();
            let psi_row: f64 = s.psi[k * n..(k + 1) * n].iter().sum();
            let filter = s.zeta[k] * s.log_pi[k].exp() * psi_row / s.alpha[last];
            assert!((m - filter).abs() < 1e-12, "z={z}: {m} vs {filter}");
        }
    }

    /// B_t = 1 after an episode end: the future of another episode says nothing about z_t+1.
    #[test]
    fn beta_next_is_one_after_done() {
        let s = RandomStream::new(3, 300, 35);
        let (b, _, _) = posterior(&s);
        for t in 0..300 {
            if s.done[t] {
                assert!(b[t * 3..(t + 1) * 3].iter().all(|&x| x == 1.0), "t={t}");
            }
        }
    }
}
