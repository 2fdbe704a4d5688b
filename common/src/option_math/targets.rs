//! Owned, reusable output buffers for the two backward passes of one stream:
//!
//! ```text
//! SOAP:  α (from the recorded ζ) → per-option GAE with Ψ (A, Q, R) → GOA G
//! PPOEM: α → posterior (B, J, C) → per-option GAE with C (A, Q, R)
//! ```
//!
//! The trainer keeps one of these per stream and calls `compute` every update: buffers are
//! resized on demand, so a steady chunk size allocates nothing after the first update.
use num_traits::Float;

use super::error::OptionMathError;
use super::goa::goa;
use super::option_gae::{option_gae, soap_gae};
use super::ppoem::ppoem_posterior;
use super::stream::StreamInputs;
use super::zeta::alpha_from;

/// Sets `len` without reallocating when it is unchanged; contents are overwritten by the passes.
fn fit<F: Float>(buf: &mut Vec<F>, len: usize) {
    buf.resize(len, F::zero());
}

/// Owned outputs, reusable across calls (resize on demand, no allocation when the size is
/// unchanged): the SOAP policy target G and value target R for one stream.
#[derive(Default, Clone, Debug)]
pub struct SoapTargets<F> {
    /// T: α_t recomputed from the recorded ζ, the behaviour probability of the taken action.
    pub alpha: Vec<F>,
    /// T×n: per-option GAE `A_t[z]` with Ψ weights.
    pub adv: Vec<F>,
    /// T×n×n: Q_t[z,z'].
    pub q: Vec<F>,
    /// T×n: value targets `R_t[z] = A_t[z] + V_t[z]`.
    pub returns: Vec<F>,
    /// T×n: GOA G_t[z'], the advantage of the SOAP policy loss.
    pub goa: Vec<F>,
}

impl<F: Float> SoapTargets<F> {
    /// Runs α, SOAP GAE and GOA for one stream into the owned buffers.
    ///
    /// # Panics
    /// If `inp` fails [`StreamInputs::validate`]; use [`SoapTargets::try_compute`] on untrusted
    /// input.
    pub fn compute(&mut self, inp: &StreamInputs<F>) {
        inp.assert_valid();
        let (t_len, n) = (inp.len(), inp.n);
        fit(&mut self.alpha, t_len);
        fit(&mut self.adv, t_len * n);
        fit(&mut self.q, t_len * n * n);
        fit(&mut self.returns, t_len * n);
        fit(&mut self.goa, t_len * n);
        alpha_from(n, inp.zeta, inp.log_pi, inp.psi, &mut self.alpha);
        soap_gae(inp, &mut self.adv, &mut self.q, &mut self.returns);
        goa(inp, &self.alpha, &self.adv, &mut self.goa);
    }

    /// [`SoapTargets::compute`] after [`StreamInputs::validate`], for input that may be malformed.
    pub fn try_compute(&mut self, inp: &StreamInputs<F>) -> Result<(), OptionMathError> {
        inp.validate()?;
        self.compute(inp);
        Ok(())
    }
}

/// Owned outputs, reusable across calls: the PPOEM posterior and its advantages for one stream.
#[derive(Default, Clone, Debug)]
pub struct PpoemTargets<F> {
    /// T: α_t recomputed from the recorded ζ.
    pub alpha: Vec<F>,
    /// T×n: B_t[z'] (ppoem_beta_next).
    pub beta_next: Vec<F>,
    /// T×n×n: J_t[z,z'] = p(z_t, z_t+1 | τ), the loss weights.
    pub joint: Vec<F>,
    /// T×n×n: C_t[z,z'] = p(z_t+1 | z_t, τ), the GAE weights.
    pub cond: Vec<F>,
    /// T×n: per-option GAE `A_t[z]` with C weights.
    pub adv: Vec<F>,
    /// T×n×n: Q_t[z,z'], the PPOEM policy advantage.
    pub q: Vec<F>,
    /// T×n: value targets `R_t[z]`.
    pub returns: Vec<F>,
}

impl<F: Float> PpoemTargets<F> {
    /// Runs α, the posterior and the C-weighted GAE for one stream into the owned buffers.
    ///
    /// # Panics
    /// If `inp` fails [`StreamInputs::validate`]; use [`PpoemTargets::try_compute`] on untrusted
    /// input.
    pub fn compute(&mut self, inp: &StreamInputs<F>) {
        inp.assert_valid();
        let (t_len, n) = (inp.len(), inp.n);
        fit(&mut self.alpha, t_len);
        fit(&mut self.beta_next, t_len * n);
        fit(&mut self.joint, t_len * n * n);
        fit(&mut self.cond, t_len * n * n);
        fit(&mut self.adv, t_len * n);
        fit(&mut self.q, t_len * n * n);
        fit(&mut self.returns, t_len * n);
        alpha_from(n, inp.zeta, inp.log_pi, inp.psi, &mut self.alpha);
        ppoem_posterior(inp, &self.alpha, &mut self.beta_next, &mut self.joint, &mut self.cond);
        option_gae(inp, &self.cond, &mut self.adv, &mut self.q, &mut self.returns);
    }

    /// [`PpoemTargets::compute`] after [`StreamInputs::validate`], for input that may be malformed.
    pub fn try_compute(&mut self, inp: &StreamInputs<F>) -> Result<(), OptionMathError> {
        inp.validate()?;
        self.compute(inp);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::ReferenceCase;
    use super::super::zeta::zeta_forward;
    use super::*;

    struct Outputs<F> {
        zeta: Vec<F>,
        soap: SoapTargets<F>,
        ppoem: PpoemTargets<F>,
    }

    /// The full pipeline in precision F from the reference inputs (ζ from the forward).
    fn run<F: Float + Default>(case: &ReferenceCase) -> Outputs<F> {
        let cast = |v: &[f64]| v.iter().map(|&x| F::from(x).expect("finite")).collect::<Vec<F>>();
        let (n, t_len) = (case.n, case.reward.len());
        let log_pi = cast(&case.log_pi);
        let psi = cast(&case.psi);
        let (mut zeta, mut alpha, mut after) = (vec![F::zero(); t_len * n], vec![F::zero(); t_len], vec![F::zero(); n]);
        zeta_forward(
            n,
            &cast(&case.zeta0),
            &log_pi,
            &psi,
            &case.done,
            &mut zeta,
            &mut alpha,
            &mut after,
        );
        let (reward, value, value_next) = (cast(&case.reward), cast(&case.value), cast(&case.value_next));
        let inp = StreamInputs {
            n,
            gamma: F::from(case.gamma).expect("finite"),
            gae_lambda: F::from(case.gae_lambda).expect("finite"),
            zeta: &zeta,
            log_pi: &log_pi,
            psi: &psi,
            reward: &reward,
            done: &case.done,
            value: &value,
            value_next: &value_next,
        };
        let mut soap = SoapTargets::default();
        soap.compute(&inp);
        let mut ppoem = PpoemTargets::default();
        ppoem.compute(&inp);
        Outputs { zeta, soap, ppoem }
    }

    /// Training runs in f32: it must agree with the f64 path (itself pinned to the reference
    /// vectors in `tests/option_math.rs`) to ~1e−4, relative to max(|x|, 1).
    #[test]
    fn f32_path_agrees_with_f64() {
        for name in ["case_3_n4_T16.json", "case_4_n4_T64.json", "case_6_n8_T40.json"] {
            let case = ReferenceCase::load(name);
            let (a, b) = (run::<f64>(&case), run::<f32>(&case));
            let fields: [(&str, &[f64], &[f32]); 12] = [
                ("zeta", &a.zeta, &b.zeta),
                ("alpha", &a.soap.alpha, &b.soap.alpha),
                ("soap_gae", &a.soap.adv, &b.soap.adv),
                ("soap_q", &a.soap.q, &b.soap.q),
                ("soap_returns", &a.soap.returns, &b.soap.returns),
                ("goa", &a.soap.goa, &b.soap.goa),
                ("ppoem_beta_next", &a.ppoem.beta_next, &b.ppoem.beta_next),
                ("ppoem_joint", &a.ppoem.joint, &b.ppoem.joint),
                ("ppoem_cond", &a.ppoem.cond, &b.ppoem.cond),
                ("ppoem_gae", &a.ppoem.adv, &b.ppoem.adv),
                ("ppoem_q", &a.ppoem.q, &b.ppoem.q),
                ("ppoem_returns", &a.ppoem.returns, &b.ppoem.returns),
            ];
            for (field, x64, x32) in fields {
                assert_eq!(x64.len(), x32.len());
                for (i, (&x, &y)) in x64.iter().zip(x32).enumerate() {
                    let y = f64::from(y);
                    assert!(
                        (x - y).abs() <= 1e-4 * x.abs().max(1.0),
                        "{name} {field}[{i}]: f64 {x} f32 {y}"
                    );
                }
            }
            // And the f64 pipeline here is the reference pipeline: spot-check it against the file.
            let goa = case.expected("goa");
            for (i, (&x, &e)) in a.soap.goa.iter().zip(&goa).enumerate() {
                assert!((x - e).abs() <= 1e-9 * x.abs().max(e.abs()) + 1e-12, "{name} goa[{i}]");
            }
        }
    }

    /// Reusing a target struct for a shorter then longer stream gives the fresh-struct answer,
    /// and recomputing at an unchanged size does not reallocate.
    #[test]
    fn buffers_are_resized_and_reused() {
        let long = ReferenceCase::load("case_3_n4_T16.json");
        let fresh = run::<f64>(&long);
        let mut reused = run::<f64>(&ReferenceCase::load("case_2_n2_T9.json")).soap;
        let inp = StreamInputs {
            n: long.n,
            gamma: long.gamma,
            gae_lambda: long.gae_lambda,
            zeta: &fresh.zeta,
            log_pi: &long.log_pi,
            psi: &long.psi,
            reward: &long.reward,
            done: &long.done,
            value: &long.value,
            value_next: &long.value_next,
        };
        reused.compute(&inp);
        assert_eq!(reused.goa, fresh.soap.goa);
        assert_eq!(reused.returns, fresh.soap.returns);
        let ptr = reused.q.as_ptr();
        reused.compute(&inp);
        assert_eq!(ptr, reused.q.as_ptr(), "same size must not reallocate");
        assert!(reused.try_compute(&StreamInputs { n: 3, ..inp }).is_err());
    }
}
