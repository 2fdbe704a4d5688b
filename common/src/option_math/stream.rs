//! The input of the backward pass: one environment stream of one chunk, T steps, n options.
//!
//! `P_t[z,z'] = exp(log_pi_t[z]) · psi_t[z,z']` is never stored: every pass recomputes it from
//! the recorded `log_pi` and `psi`, so the learner needs nothing the actor did not record.
//!
//! | field        | shape  | index                 | meaning                                   |
//! |--------------|--------|-----------------------|-------------------------------------------|
//! | `zeta`       | T×n    | `[t*n + z]`           | behaviour ζ_t(z)                          |
//! | `log_pi`     | T×n    | `[t*n + z]`           | log π_θ(a_t \| s_t, z)                    |
//! | `psi`        | T×n×n  | `[(t*n + z)*n + z']`  | Ψ_t[z,z'] = π_ψ(z' \| s_t, a_t, z)        |
//! | `reward`     | T      | `[t]`                 | r_t                                       |
//! | `done`       | T      | `[t]`                 | terminated_t ∨ truncated_t                |
//! | `value`      | T×n    | `[t*n + z]`           | V(s_t, z)                                 |
//! | `value_next` | T×n    | `[t*n + z']`          | Vnext_t[z'] (ARCHITECTURE.md, "What a step records")        |
use num_traits::Float;

use super::error::OptionMathError;

/// Read-only view of one environment stream of one chunk (T steps, n options).
///
/// Borrowed rather than owned so the learner can point it straight into a received trajectory
/// buffer; call [`StreamInputs::validate`] on anything that came over the wire before handing it
/// to the backward passes, which panic on inconsistent shapes.
#[derive(Clone, Copy, Debug)]
pub struct StreamInputs<'a, F> {
    /// Number of options n (≥ 1).
    pub n: usize,
    /// Discount γ.
    pub gamma: F,
    /// GAE λ.
    pub gae_lambda: F,
    /// T×n behaviour ζ_t, the causal option distribution the actor acted with.
    pub zeta: &'a [F],
    /// T×n log π_θ(a_t | s_t, z) of the taken action under each option.
    pub log_pi: &'a [F],
    /// T×n×n π_ψ(z' | s_t, a_t, z), rows (fixed z) summing to 1.
    pub psi: &'a [F],
    /// T rewards r_t.
    pub reward: &'a [F],
    /// T flags: the episode ended after step t (terminated or truncated).
    pub done: &'a [bool],
    /// T×n option values V(s_t, z).
    pub value: &'a [F],
    /// T×n bootstrap values of s_{t+1}: 0 if terminated, V(final_obs, z') if truncated,
    /// V_{t+1}[z'] inside the chunk, the chunk's bootstrap values at t = T−1.
    pub value_next: &'a [F],
}

impl<'a, F: Float> StreamInputs<'a, F> {
    /// T, the number of steps; taken from `reward` (one per step), the other fields must agree.
    pub fn len(&self) -> usize {
        self.reward.len()
    }

    /// Whether the stream has no steps (every pass is then a no-op).
    pub fn is_empty(&self) -> bool {
        self.reward.is_empty()
    }

    /// Checks that n ≥ 1 and every slice has the length implied by T = `reward.len()` and n.
    ///
    /// This is the gate between untrusted trajectories and the index arithmetic of the passes.
    pub fn validate(&self) -> Result<(), OptionMathError> {
        let n = self.n;
        if n == 0 {
            return Err(OptionMathError::NoOptions);
        }
        let t = self.len();
        // Saturating: an absurd n cannot wrap around to a matching length.
        let tn = t.saturating_mul(n);
        let tnn = tn.saturating_mul(n);
        OptionMathError::check("done", "T", t, self.done.len())?;
        OptionMathError::check("zeta", "T×n", tn, self.zeta.len())?;
        OptionMathError::check("log_pi", "T×n", tn, self.log_pi.len())?;
        OptionMathError::check("psi", "T×n×n", tnn, self.psi.len())?;
        OptionMathError::check("value", "T×n", tn, self.value.len())?;
        OptionMathError::check("value_next", "T×n", tn, self.value_next.len())?;
        Ok(())
    }

    /// Panics with the [`OptionMathError`] message: the passes' precondition, checked once per
    /// call (O(1)) so a bad shape fails loudly instead of reading the wrong elements.
    pub(crate) fn assert_valid(&self) {
        if let Err(e) = self.validate() {
            panic!("invalid StreamInputs: {e}");
        }
    }

    /// P_t[z,z'] = π_θ(a_t|s_t,z)·Ψ_t[z,z'] for one entry; `pi_a` is exp(log_pi_t[z]).
    #[inline]
    pub(crate) fn joint(&self, pi_a: F, t: usize, z: usize, z_next: usize) -> F {
        pi_a * self.psi[(t * self.n + z) * self.n + z_next]
    }
}

/// Panics with a message naming `field` when a function argument has the wrong length.
pub(crate) fn assert_len(field: &'static str, shape: &'static str, expected: usize, actual: usize) {
    if let Err(e) = OptionMathError::check(field, shape, expected, actual) {
        panic!("{e}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs<'a>(n: usize, zeta: &'a [f64], psi: &'a [f64], reward: &'a [f64]) -> StreamInputs<'a, f64> {
        StreamInputs {
            n,
            gamma: 0.99,
            gae_lambda: 0.95,
            zeta,
            log_pi: zeta,
            psi,
            reward,
            done: &[false, true],
            value: zeta,
            value_next: zeta,
        }
    }

    #[test]
    fn validate_accepts_consistent_shapes() {
        let v = [0.5; 4];
        let p = [0.25; 8];
        let inp = inputs(2, &v, &p, &[0.0, 1.0]);
        assert_eq!(inp.len(), 2);
        assert!(!inp.is_empty());
        assert_eq!(inp.validate(), Ok(()));
    }

    #[test]
    fn validate_names_the_wrong_field() {
        let v = [0.5; 4];
        let p = [0.25; 7];
        let err = inputs(2, &v, &p, &[0.0, 1.0]).validate().unwrap_err();
        assert_eq!(
            err,
            OptionMathError::ShapeMismatch {
                field: "psi",
                expected: 8,
                actual: 7,
                shape: "T×n×n"
            }
        );
        assert_eq!(
            inputs(0, &v, &p, &[0.0, 1.0]).validate(),
            Err(OptionMathError::NoOptions)
        );
    }
}
