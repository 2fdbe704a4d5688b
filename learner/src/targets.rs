//! The backward pass over a rollout (DESIGN §4): per stream, the algorithm's advantages and value
//! targets, written into flat per-sample arrays the minibatches gather from.
//!
//! SOAP: A = option GAE with Ψ, R = A + V, advantage G = GOA (n per sample, over z').
//! PPOEM: posterior J and C, Q = option GAE with C (n×n per sample), R from it.
//! PPO: n = 1, where the option GAE is exactly SB3's GAE and G = A.
use soap_common::config::Algo;
use soap_common::option_math::{alpha_from, goa, option_gae, ppoem_posterior, soap_gae};
use soap_common::trajectory::Rollout;

/// Per-sample training targets for one rollout, in the rollout's env-major sample order.
#[derive(Clone, Debug, Default)]
pub struct Targets {
    /// α_t under the behaviour policy, L.
    pub alpha: Vec<f32>,
    /// The advantage fed to the loss: SOAP G (L×n), PPOEM Q (L×n×n), PPO A (L×1).
    pub adv: Vec<f32>,
    /// Value targets R (L×n).
    pub returns: Vec<f32>,
    /// PPOEM posterior J (L×n×n); empty otherwise.
    pub joint: Vec<f32>,
    /// Scratch for the option GAE outputs an algorithm does not keep.
    scratch_adv: Vec<f32>,
    scratch_q: Vec<f32>,
    scratch_b: Vec<f32>,
    scratch_c: Vec<f32>,
}

impl Targets {
    /// Runs the backward pass of `algo` over every stream of `rollout`.
    pub fn compute(&mut self, algo: Algo, rollout: &Rollout, gamma: f32, gae_lambda: f32) {
        let shape = rollout.shape;
        let (n, t_len, len) = (shape.n_options, shape.n_steps, shape.len());
        let adv_width = match algo {
            Algo::Soap | Algo::Ppo => n,
            Algo::Ppoem => n * n,
        };
        resize(&mut self.alpha, len);
        resize(&mut self.adv, len * adv_width);
        resize(&mut self.returns, len * n);
        resize(&mut self.scratch_adv, t_len * n);
        resize(&mut self.scratch_q, t_len * n * n);
        if algo == Algo::Ppoem {
            resize(&mut self.joint, len * n * n);
            resize(&mut self.scratch_b, t_len * n);
            resize(&mut self.scratch_c, t_len * n * n);
        } else {
            self.joint.clear();
        }

        for e in 0..shape.n_envs {
            let inp = rollout.stream(e, gamma, gae_lambda);
            let steps = e * t_len..(e + 1) * t_len;
            let alpha = &mut self.alpha[steps.clone()];
            alpha_from(n, inp.zeta, inp.log_pi, inp.psi, alpha);
            let returns = &mut self.returns[steps.start * n..steps.end * n];
            match algo {
                Algo::Soap => {
                    soap_gae(&inp, &mut self.scratch_adv, &mut self.scratch_q, returns);
                    goa(
                        &inp,
                        alpha,
                        &self.scratch_adv,
                        &mut self.adv[steps.start * n..steps.end * n],
                    );
                }
                Algo::Ppo => {
                    soap_gae(
                        &inp,
                        &mut self.adv[steps.start * n..steps.end * n],
                        &mut self.scratch_q,
                        returns,
                    );
                }
                Algo::Ppoem => {
                    let joint = &mut self.joint[steps.start * n * n..steps.end * n * n];
                    ppoem_posterior(&inp, alpha, &mut self.scratch_b, joint, &mut self.scratch_c);
                    let q = &mut self.adv[steps.start * n * n..steps.end * n * n];
                    option_gae(&inp, &self.scratch_c, &mut self.scratch_adv, q, returns);
                }
            }
        }
    }

    /// Explained variance 1 − Var(R − V)/Var(R) of the ζ-weighted option values (CleanRL's
    /// `losses/explained_variance`; with n = 1 exactly the usual one). NaN when Var(R) = 0.
    pub fn explained_variance(&self, rollout: &Rollout) -> f64 {
        let n = rollout.shape.n_options;
        let weighted = |x: &[f32]| -> Vec<f64> {
            x.chunks(n)
                .zip(rollout.zeta.chunks(n))
                .map(|(v, z)| v.iter().zip(z).map(|(&v, &z)| v as f64 * z as f64).sum())
                .collect()
        };
        let (y, v) = (weighted(&self.returns), weighted(&rollout.value));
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

fn resize(v: &mut Vec<f32>, len: usize) {
    v.resize(len, 0.0);
}
