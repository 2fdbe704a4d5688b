//! The causal option forward (eqs. 18-19, ARCHITECTURE.md, "The causal forward: ζ and α"), run online by the actor and
//! replayed by the learner:
//!
//! ```text
//! P_t[z,z']    = π_θ(a_t|s_t,z) · Ψ_t[z,z']
//! α_t          = Σ_{z,z'} ζ_t(z) · P_t[z,z']                 (= p(a_t | s_0:t, a_0:t−1))
//! ζ_{t+1}(z')  = Σ_z ζ_t(z) · P_t[z,z'] / α_t                 (reset to 1/n after a done step)
//! ```
//!
//! α_t must be positive (it is a probability of the taken action; Ψ is smoothed so it cannot be
//! exactly zero unless π underflows). A zero α_t gives non-finite outputs, never a panic.
use num_traits::Float;

use super::stream::assert_len;

/// The shared body of [`zeta_step`] and [`zeta_forward`]: `pi_a(z)` yields π_θ(a_t|s_t,z), so
/// the stream version can exponentiate `log_pi` on the fly without a scratch buffer.
#[inline]
fn step_with<F: Float>(zeta: &[F], pi_a: impl Fn(usize) -> F, psi: &[F], zeta_next: &mut [F]) -> F {
    let n = zeta.len();
    if n == 0 {
        // No options: nothing can explain the action (and `chunks_exact(0)` is undefined).
        return F::zero();
    }
    zeta_next.iter_mut().for_each(|x| *x = F::zero());
    for (z, (&zeta_z, psi_row)) in zeta.iter().zip(psi.chunks_exact(n)).enumerate() {
        let w = zeta_z * pi_a(z);
        for (acc, &p) in zeta_next.iter_mut().zip(psi_row) {
            *acc = *acc + w * p;
        }
    }
    // Σ_z' of the unnormalised ζ_{t+1} is exactly α_t.
    let alpha = zeta_next.iter().fold(F::zero(), |a, &x| a + x);
    zeta_next.iter_mut().for_each(|x| *x = *x / alpha);
    alpha
}

/// 1/n, the episode-start option distribution.
#[inline]
pub(crate) fn uniform<F: Float>(n: usize) -> F {
    // NumCast from usize into a float type never fails; the fallback only satisfies the types.
    F::from(n).map_or_else(F::zero, |nf| F::one() / nf)
}

/// One online step of the causal forward (paper eqs. 18-19): given ζ_t (n), π_θ(a_t|s_t,z) (n,
/// probabilities, not logs) and Ψ_t (n×n), writes ζ_{t+1} (un-reset) into `zeta_next` and
/// returns α_t.
///
/// The actor calls this once per environment step after sampling a_t; resetting after a done
/// step is the caller's job because only it knows whether the episode ended.
///
/// # Panics
/// If `pi_a`, `zeta_next` are not of length n = `zeta.len()` or `psi` not of length n².
pub fn zeta_step<F: Float>(zeta: &[F], pi_a: &[F], psi: &[F], zeta_next: &mut [F]) -> F {
    let n = zeta.len();
    assert_len("pi_a", "n", n, pi_a.len());
    assert_len("psi", "n×n", n * n, psi.len());
    assert_len("zeta_next", "n", n, zeta_next.len());
    step_with(zeta, |z| pi_a[z], psi, zeta_next)
}

/// What [`zeta_forward`] writes: ζ_t (T×n), α_t (T) and ζ after the last step (n), which the
/// actor carries into the next chunk.
pub struct ZetaTrace<'a, F> {
    /// ζ_t for every step, T×n.
    pub zeta: &'a mut [F],
    /// α_t for every step, T.
    pub alpha: &'a mut [F],
    /// ζ after the last step, n (reset to 1/n if that step is done).
    pub zeta_after: &'a mut [F],
}

/// The forward over a whole stream starting from `zeta0` (n): writes ζ_t and α_t into `out`,
/// resets ζ to 1/n after a done step, and writes ζ after the last step.
///
/// T is `done.len()`.
///
/// # Panics
/// If `zeta0`, `out.zeta_after` are not of length n, `log_pi`, `out.zeta` not T×n, `psi` not
/// T×n×n or `out.alpha` not T.
pub fn zeta_forward<F: Float>(n: usize, zeta0: &[F], log_pi: &[F], psi: &[F], done: &[bool], out: ZetaTrace<'_, F>) {
    let ZetaTrace {
        zeta,
        alpha,
        zeta_after,
    } = out;
    let t_len = done.len();
    assert_len("zeta0", "n", n, zeta0.len());
    assert_len("log_pi", "T×n", t_len * n, log_pi.len());
    assert_len("psi", "T×n×n", t_len * n * n, psi.len());
    assert_len("zeta", "T×n", t_len * n, zeta.len());
    assert_len("alpha", "T", t_len, alpha.len());
    assert_len("zeta_after", "n", n, zeta_after.len());
    if t_len == 0 {
        zeta_after.copy_from_slice(zeta0);
        return;
    }
    zeta[..n].copy_from_slice(zeta0);
    let reset = uniform::<F>(n);
    for t in 0..t_len {
        let (head, tail) = zeta.split_at_mut((t + 1) * n);
        let current = &head[t * n..];
        let next: &mut [F] = if t + 1 < t_len {
            &mut tail[..n]
        } else {
            &mut *zeta_after
        };
        let log_pi_t = &log_pi[t * n..(t + 1) * n];
        let psi_t = &psi[t * n * n..(t + 1) * n * n];
        alpha[t] = step_with(current, |z| log_pi_t[z].exp(), psi_t, next);
        if done[t] {
            next.iter_mut().for_each(|x| *x = reset);
        }
    }
}

/// [`zeta_forward`] into new buffers: (ζ_t T×n, α_t T, ζ after the last step n).
pub fn zeta_forward_owned<F: Float>(
    n: usize,
    zeta0: &[F],
    log_pi: &[F],
    psi: &[F],
    done: &[bool],
) -> (Vec<F>, Vec<F>, Vec<F>) {
    let t_len = done.len();
    let (mut zeta, mut alpha, mut zeta_after) =
        (vec![F::zero(); t_len * n], vec![F::zero(); t_len], vec![F::zero(); n]);
    let out = ZetaTrace {
        zeta: &mut zeta,
        alpha: &mut alpha,
        zeta_after: &mut zeta_after,
    };
    zeta_forward(n, zeta0, log_pi, psi, done, out);
    (zeta, alpha, zeta_after)
}

/// α_t = Σ_{z,z'} ζ_t(z) P_t[z,z'] from stored ζ (the learner recomputes α from what the actor
/// recorded, so it needs no α field in the trajectory format).
///
/// T is `alpha.len()`.
///
/// # Panics
/// If `zeta`, `log_pi` are not T×n or `psi` not T×n×n.
pub fn alpha_from<F: Float>(n: usize, zeta: &[F], log_pi: &[F], psi: &[F], alpha: &mut [F]) {
    let t_len = alpha.len();
    assert_len("zeta", "T×n", t_len * n, zeta.len());
    assert_len("log_pi", "T×n", t_len * n, log_pi.len());
    assert_len("psi", "T×n×n", t_len * n * n, psi.len());
    for (t, a) in alpha.iter_mut().enumerate() {
        let mut sum = F::zero();
        for z in 0..n {
            let w = zeta[t * n + z] * log_pi[t * n + z].exp();
            let row = &psi[(t * n + z) * n..(t * n + z + 1) * n];
            let row_sum = row.iter().fold(F::zero(), |acc, &p| acc + p);
            sum = sum + w * row_sum;
        }
        *a = sum;
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::RandomStream;
    use super::*;

    /// ζ_{t+1} is a distribution after every step, and exactly uniform after a done step.
    #[test]
    fn zeta_stays_normalised() {
        for &(n, t_len, seed) in &[(2, 300, 1u64), (4, 1000, 2), (8, 500, 3)] {
            let s = RandomStream::new(n, t_len, seed);
            assert!(s.done.iter().any(|&d| d), "the stream should contain episode ends");
            for t in 0..t_len {
                let row = &s.zeta[t * n..(t + 1) * n];
                let total: f64 = row.iter().sum();
                assert!((total - 1.0).abs() < 1e-12, "t={t}: Σζ = {total}");
                assert!(row.iter().all(|&x| (0.0..=1.0).contains(&x)), "t={t}: {row:?}");
                if t > 0 && s.done[t - 1] {
                    assert!(row.iter().all(|&x| x == 1.0 / n as f64), "t={t}: not reset {row:?}");
                }
            }
            let total: f64 = s.zeta_after.iter().sum();
            assert!((total - 1.0).abs() < 1e-12);
        }
    }

    // Index loops mirror the Σ notation being checked.
    #[allow(clippy::needless_range_loop)]
    /// The whole-stream forward, the single step and `alpha_from` agree with a direct evaluation
    /// of the defining sums.
    #[test]
    fn forward_matches_direct_sums() {
        let n = 3;
        let s = RandomStream::new(n, 50, 7);
        let mut alpha = vec![0.0; 50];
        alpha_from(n, &s.zeta, &s.log_pi, &s.psi, &mut alpha);
        for t in 0..50 {
            let mut unnorm = [0.0f64; 3];
            let mut direct_alpha = 0.0;
            for z in 0..n {
                for zn in 0..n {
                    let p = s.log_pi[t * n + z].exp() * s.psi[(t * n + z) * n + zn];
                    unnorm[zn] += s.zeta[t * n + z] * p;
                    direct_alpha += s.zeta[t * n + z] * p;
                }
            }
            assert!((alpha[t] - direct_alpha).abs() <= 1e-14 * direct_alpha);
            assert!((s.alpha[t] - direct_alpha).abs() <= 1e-14 * direct_alpha);
            let pi: Vec<f64> = s.log_pi[t * n..(t + 1) * n].iter().map(|l| l.exp()).collect();
            let mut next = [0.0; 3];
            let a = zeta_step(
                &s.zeta[t * n..(t + 1) * n],
                &pi,
                &s.psi[t * n * n..(t + 1) * n * n],
                &mut next,
            );
            assert!((a - direct_alpha).abs() <= 1e-14 * direct_alpha);
            for zn in 0..n {
                assert!((next[zn] - unnorm[zn] / direct_alpha).abs() < 1e-14);
            }
        }
    }

    #[test]
    fn empty_stream_passes_zeta0_through() {
        let mut after = [0.0; 2];
        let out = ZetaTrace {
            zeta: &mut [],
            alpha: &mut [],
            zeta_after: &mut after,
        };
        zeta_forward::<f64>(2, &[0.3, 0.7], &[], &[], &[], out);
        assert_eq!(after, [0.3, 0.7]);
    }

    #[test]
    #[should_panic(expected = "psi")]
    fn zeta_step_rejects_a_wrong_psi_length() {
        let mut next = [0.0; 2];
        zeta_step(&[0.5, 0.5], &[0.5, 0.5], &[1.0, 0.0, 0.0], &mut next);
    }
}
