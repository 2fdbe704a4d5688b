//! The learner's backward pass over a whole rollout: for every env stream, the algorithm's
//! advantages and value targets, written into flat per-sample arrays the minibatches gather
//! from. The one implementation both training and the reference-vector tests run.
//!
//! ```text
//! SOAP:  α (from the recorded ζ) → per-option GAE with Ψ (A, Q, R)      → GOA G   advantage G
//! PPOEM: α → posterior (B, J, C) → per-option GAE with C (A, Q, R)                advantage Q
//! PPO:   n = 1, where the option GAE is exactly SB3's GAE                          advantage A
//! PPOC:  scalar GAE along the sampled options (DAC's low MDP) from z_{t−1}          advantage A
//!        (the soap-rl variant: per-option GAE with Ψ = the option transition H)    advantage A
//! DAC:   low- and high-MDP GAE (option_math::dac) from z_{t−1} and H              advantages A_L, A_H
//! ```
//!
//! Every output covers all streams, stream-major in the rollout's sample order (`[e*T + t]`
//! times the per-sample width), so the intermediates of each equation stay inspectable.
//! Buffers are resized on demand: a steady rollout size allocates nothing after the first call.
use num_traits::Float;

use super::dac::{dac_gae, option_of, previous_options};
use super::goa::goa;
use super::option_gae::{option_gae, soap_gae};
use super::ppoem::ppoem_posterior;
use super::stream::StreamInputs;
use super::zeta::alpha_from;

/// Which backward pass a rollout gets, and which of its outputs the loss takes as the
/// advantage: what an algorithm asks of [`Targets`] (`crate::algo::Algorithm::backward`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backward {
    /// Per-option GAE with Ψ, then the generalised option advantage G (SOAP); advantage G (n).
    Goa,
    /// Per-option GAE with Ψ (PPO and PPO-LSTM with n = 1, where it is SB3's GAE; the soap-rl
    /// PPOC variant with Ψ = the option transition H); advantage A (n).
    OptionGae,
    /// The posterior (B, J, C), then per-option GAE with C (PPOEM); advantage Q (n×n).
    Posterior,
    /// GAE along the options sampled from z_{t−1} (DAC's low and high MDP; PPOC as the authors'
    /// final code trains it); advantage the low MDP's A at the taken option (n).
    TakenOption,
    /// As [`Backward::TakenOption`] (DAC); advantage the low MDP's `[A, R]` (2), the high MDP's
    /// beside it in [`Targets::dac_high`].
    TwoMdps,
}

impl Backward {
    /// Whether the pass runs along sampled options (and so reads z_{−1} from `state0`).
    fn sampled_options(self) -> bool {
        matches!(self, Backward::TakenOption | Backward::TwoMdps)
    }
}

/// Per-sample training targets of one rollout, and the intermediates that produced them.
#[derive(Clone, Debug)]
pub struct Targets<F> {
    /// L: α_t under the behaviour policy, recomputed from the recorded ζ, log π and Ψ.
    pub alpha: Vec<F>,
    /// L×n: per-option GAE `A_t[z]` (weights Ψ for SOAP/PPO, C for PPOEM).
    pub gae: Vec<F>,
    /// L×n×n: `Q_t[z,z']`.
    pub q: Vec<F>,
    /// L×n: value targets `R_t[z] = A_t[z] + V_t[z]`.
    pub returns: Vec<F>,
    /// L×n: SOAP's generalised option advantage G_t[z']; empty for the other algorithms.
    pub goa: Vec<F>,
    /// L×n: PPOEM's B_t[z']; empty otherwise.
    pub beta_next: Vec<F>,
    /// L×n×n: PPOEM's posterior J_t[z,z'] = p(z_t, z_t+1 | τ), the loss weights; empty otherwise.
    pub joint: Vec<F>,
    /// L×n×n: PPOEM's C_t[z,z'] = p(z_t+1 | z_t, τ), the GAE weights; empty otherwise.
    pub cond: Vec<F>,
    /// L×n: PPOC's and DAC's z_{t−1} one-hot (zeros at an episode start); empty otherwise.
    pub prev_option: Vec<F>,
    /// L×2: the low-MDP `[A_t, R_t]` of PPOC and DAC (GAE along the sampled options); empty
    /// otherwise.
    pub dac_low: Vec<F>,
    /// L×2: DAC's high-MDP `[A_t, R_t]` (also computed, unused, for PPOC); empty otherwise.
    pub dac_high: Vec<F>,
    backward: Option<Backward>,
}

impl<F> Default for Targets<F> {
    fn default() -> Self {
        Self {
            alpha: Vec::new(),
            gae: Vec::new(),
            q: Vec::new(),
            returns: Vec::new(),
            goa: Vec::new(),
            beta_next: Vec::new(),
            joint: Vec::new(),
            cond: Vec::new(),
            prev_option: Vec::new(),
            dac_low: Vec::new(),
            dac_high: Vec::new(),
            backward: None,
        }
    }
}

fn fit<F: Float>(buf: &mut Vec<F>, len: usize) {
    buf.resize(len, F::zero());
}

impl<F: Float> Targets<F> {
    /// Runs the backward pass `backward` over `streams` (all of the same length T).
    ///
    /// # Panics
    /// If a stream fails [`StreamInputs::validate`] or the streams differ in length or n: the
    /// learner only builds streams from rollouts whose shapes the chunk decoder checked.
    pub fn compute(&mut self, backward: Backward, streams: &[StreamInputs<'_, F>]) {
        self.compute_with_state0(backward, streams, &[]);
    }

    /// As [`Targets::compute`], with the rollout's per-env acting state (`Rollout::state0`,
    /// E×state_dim): a pass along sampled options ([`Backward::TakenOption`],
    /// [`Backward::TwoMdps`]) reads each stream's z_{−1} from it (E×n); the others ignore it.
    ///
    /// # Panics
    /// As [`Targets::compute`], and for a pass along sampled options when `state0` is not E×n.
    pub fn compute_with_state0(&mut self, backward: Backward, streams: &[StreamInputs<'_, F>], state0: &[F]) {
        let Some(first) = streams.first() else {
            return;
        };
        let (n, t_len) = (first.n, first.len());
        let len = t_len * streams.len();
        let ppoem = backward == Backward::Posterior;
        fit(&mut self.alpha, len);
        fit(&mut self.gae, len * n);
        fit(&mut self.q, len * n * n);
        fit(&mut self.returns, len * n);
        fit(&mut self.goa, if backward == Backward::Goa { len * n } else { 0 });
        fit(&mut self.beta_next, if ppoem { len * n } else { 0 });
        fit(&mut self.joint, if ppoem { len * n * n } else { 0 });
        fit(&mut self.cond, if ppoem { len * n * n } else { 0 });
        let low_mdp = backward.sampled_options();
        fit(&mut self.prev_option, if low_mdp { len * n } else { 0 });
        fit(&mut self.dac_low, if low_mdp { len * 2 } else { 0 });
        fit(&mut self.dac_high, if low_mdp { len * 2 } else { 0 });
        if low_mdp {
            assert_eq!(state0.len(), streams.len() * n, "{backward:?} needs state0 of E×n");
        }
        self.backward = Some(backward);

        for (e, inp) in streams.iter().enumerate() {
            inp.assert_valid();
            assert!(
                inp.n == n && inp.len() == t_len,
                "stream {e} differs in shape from stream 0"
            );
            let steps = e * t_len..(e + 1) * t_len;
            let per = |w: usize| steps.start * w..steps.end * w;
            let alpha = &mut self.alpha[steps.clone()];
            alpha_from(n, inp.zeta, inp.log_pi, inp.psi, alpha);
            let (gae, q, returns) = (
                &mut self.gae[per(n)],
                &mut self.q[per(n * n)],
                &mut self.returns[per(n)],
            );
            match backward {
                Backward::Goa => {
                    soap_gae(inp, gae, q, returns);
                    goa(inp, alpha, gae, &mut self.goa[per(n)]);
                }
                // With Ψ the option transition H_t (the soap-rl PPOC variant), the per-option GAE
                // mixes the per-option targets by (1 − β)·1[z' = z] + β·π_Ω(z'|s).
                Backward::OptionGae => soap_gae(inp, gae, q, returns),
                Backward::TakenOption | Backward::TwoMdps => {
                    let prev = &mut self.prev_option[per(n)];
                    previous_options(inp, &state0[e * n..(e + 1) * n], prev);
                    let (low, high) = (&mut self.dac_low[per(2)], &mut self.dac_high[per(2)]);
                    dac_gae(inp, prev, low, high);
                    taken_option_views(inp, low, gae, returns);
                }
                Backward::Posterior => {
                    let cond = &mut self.cond[per(n * n)];
                    ppoem_posterior(
                        inp,
                        alpha,
                        &mut self.beta_next[per(n)],
                        &mut self.joint[per(n * n)],
                        cond,
                    );
                    option_gae(inp, cond, gae, q, returns);
                }
            }
        }
    }

    /// The advantage the loss uses, per sample, as [`Backward`] lists it for each pass.
    ///
    /// # Panics
    /// Before the first [`Targets::compute`].
    pub fn adv(&self) -> &[F] {
        match self.backward.expect("Targets::adv before compute") {
            Backward::Goa => &self.goa,
            Backward::Posterior => &self.q,
            Backward::OptionGae | Backward::TakenOption => &self.gae,
            Backward::TwoMdps => &self.dac_low,
        }
    }

    /// Explained variance 1 − Var(R − V)/Var(R) of the ζ-weighted option values (CleanRL's
    /// `losses/explained_variance`; with n = 1 exactly the usual one), given the rollout's
    /// recorded ζ and V (L×n each). NaN when Var(R) = 0.
    pub fn explained_variance(&self, zeta: &[F], value: &[F]) -> f64 {
        let n = self.returns.len() / self.alpha.len().max(1);
        let weighted = |x: &[F]| -> Vec<f64> {
            x.chunks(n.max(1))
                .zip(zeta.chunks(n.max(1)))
                .map(|(v, z)| {
                    v.iter()
                        .zip(z)
                        .map(|(&v, &z)| (v * z).to_f64().unwrap_or(f64::NAN))
                        .sum()
                })
                .collect()
        };
        let (y, v) = (weighted(&self.returns), weighted(value));
        let var = |x: &[f64]| {
            let m = x.iter().sum::<f64>() / x.len() as f64;
            x.iter().map(|a| (a - m).powi(2)).sum::<f64>() / x.len() as f64
        };
        let resid: Vec<f64> = y.iter().zip(&v).map(|(a, b)| a - b).collect();
        let var_y = var(&y);
        if var_y == 0.0 {
            f64::NAN
        } else {
            1.0 - var(&resid) / var_y
        }
    }
}

/// The per-option views of a low-MDP pass: `A_t[z_t]`, `R_t[z_t]` at the taken option z_t, and
/// for the untaken options advantage 0 with their own value as target (the losses read the
/// taken entry; explained variance reads them all).
fn taken_option_views<F: Float>(inp: &StreamInputs<'_, F>, low: &[F], gae: &mut [F], returns: &mut [F]) {
    let n = inp.n;
    for t in 0..inp.len() {
        let z = option_of(&inp.zeta[t * n..(t + 1) * n]);
        for k in 0..n {
            let (a, r) = match k == z {
                true => (low[2 * t], low[2 * t + 1]),
                false => (F::zero(), inp.value[t * n + k]),
            };
            gae[t * n + k] = a;
            returns[t * n + k] = r;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{OwnedStream, ReferenceCase};
    use super::super::zeta::zeta_forward_owned;
    use super::*;

    /// A reference case's stream in precision F, with ζ from the causal forward.
    fn stream_of<F: Float>(case: &ReferenceCase) -> OwnedStream<F> {
        let cast = |v: &[f64]| v.iter().map(|&x| F::from(x).expect("finite")).collect::<Vec<F>>();
        let n = case.n;
        let (log_pi, psi) = (cast(&case.log_pi), cast(&case.psi));
        let (zeta, _, _) = zeta_forward_owned(n, &cast(&case.zeta0), &log_pi, &psi, &case.done);
        OwnedStream {
            n,
            gamma: F::from(case.gamma).expect("finite"),
            gae_lambda: F::from(case.gae_lambda).expect("finite"),
            zeta,
            log_pi,
            psi,
            reward: cast(&case.reward),
            done: case.done.clone(),
            value: cast(&case.value),
            value_next: cast(&case.value_next),
        }
    }

    /// The SOAP and PPOEM passes of one case: (soap, ppoem).
    fn run<F: Float>(case: &OwnedStream<F>, streams: usize) -> (Targets<F>, Targets<F>) {
        let inputs = vec![case.inputs(); streams];
        let (mut soap, mut ppoem) = (Targets::default(), Targets::default());
        soap.compute(Backward::Goa, &inputs);
        ppoem.compute(Backward::Posterior, &inputs);
        (soap, ppoem)
    }

    /// Training runs in f32: it must agree with the f64 path to ~1e−4 relative to max(|x|, 1),
    /// and the f64 path is the reference one (every field against the file to 1e−9).
    #[test]
    fn f32_path_agrees_with_f64_and_f64_with_the_vectors() {
        for name in ["case_3_n4_T16.json", "case_4_n4_T64.json", "case_6_n8_T40.json"] {
            let case = ReferenceCase::load(name);
            let ((s64, p64), (s32, p32)) = (run(&stream_of::<f64>(&case), 1), run(&stream_of::<f32>(&case), 1));
            let fields: [(&str, &[f64], &[f32]); 11] = [
                ("alpha", &s64.alpha, &s32.alpha),
                ("soap_gae", &s64.gae, &s32.gae),
                ("soap_q", &s64.q, &s32.q),
                ("soap_returns", &s64.returns, &s32.returns),
                ("goa", &s64.goa, &s32.goa),
                ("ppoem_beta_next", &p64.beta_next, &p32.beta_next),
                ("ppoem_joint", &p64.joint, &p32.joint),
                ("ppoem_cond", &p64.cond, &p32.cond),
                ("ppoem_gae", &p64.gae, &p32.gae),
                ("ppoem_q", &p64.q, &p32.q),
                ("ppoem_returns", &p64.returns, &p32.returns),
            ];
            for (field, x64, x32) in fields {
                let expected = case.expected(field);
                assert_eq!(
                    (x64.len(), x32.len()),
                    (expected.len(), expected.len()),
                    "{name} {field}"
                );
                for (i, ((&x, &y), &e)) in x64.iter().zip(x32).zip(&expected).enumerate() {
                    let y = f64::from(y);
                    assert!(
                        (x - y).abs() <= 1e-4 * x.abs().max(1.0),
                        "{name} {field}[{i}]: f64 {x} f32 {y}"
                    );
                    assert!(
                        (x - e).abs() <= 1e-9 * x.abs().max(e.abs()) + 1e-12,
                        "{name} {field}[{i}]: {x} vs {e}"
                    );
                }
            }
            assert_eq!(s64.adv(), &s64.goa[..]);
            assert_eq!(p64.adv(), &p64.q[..]);
        }
    }

    /// Streams are independent: k copies of a stream give k copies of its targets, side by side;
    /// a shorter-then-longer reuse gives the fresh answer, and an unchanged size does not
    /// reallocate.
    #[test]
    fn streams_are_laid_out_side_by_side_and_buffers_are_reused() {
        let case = stream_of::<f64>(&ReferenceCase::load("case_3_n4_T16.json"));
        let (one, _) = run(&case, 1);
        let (three, three_ppoem) = run(&case, 3);
        assert_eq!(three.goa, [one.goa.clone(), one.goa.clone(), one.goa.clone()].concat());
        assert_eq!(three.returns.len(), 3 * one.returns.len());
        let mut reused = three_ppoem;
        reused.compute(Backward::Goa, &[case.inputs()]);
        assert_eq!(reused.goa, one.goa);
        assert!(reused.joint.is_empty(), "PPOEM outputs cleared for SOAP");
        let ptr = reused.q.as_ptr();
        reused.compute(Backward::Goa, &[case.inputs()]);
        assert_eq!(ptr, reused.q.as_ptr(), "same size must not reallocate");
    }
}
