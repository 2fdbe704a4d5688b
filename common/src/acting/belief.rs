//! The acting memory of SOAP and PPOEM (and PPO, with one option): each env's causal option
//! belief ζ, advanced after every step by ζ_{t+1}(z') = Σ_z ζ_t(z) π_θ(a_t|s_t,z) Ψ_t[z,z'] / α_t
//! and reset to 1/n at an episode start (ARCHITECTURE.md, "Acting").
use rand_chacha::ChaCha8Rng;

use super::memory::{Acted, ActingMemory, Zetas};
use crate::model::{ActOut, InferenceNet, ModelError};
use crate::option_math::zeta_step;
use crate::trajectory::Rollout;

/// ζ per env, with the buffers of its step.
pub(super) struct Belief<'a> {
    policy: &'a InferenceNet,
    zeta: Zetas,
    /// Ψ_t of every env (E×n×n).
    psi: Vec<f32>,
    pi_a: Vec<f32>,
    zeta_next: Vec<f32>,
}

impl<'a> Belief<'a> {
    /// The belief `zeta` of the envs acting with `policy`.
    pub(super) fn new(policy: &'a InferenceNet, zeta: Zetas) -> Self {
        let n = zeta.n();
        Belief {
            policy,
            zeta,
            psi: Vec::new(),
            pi_a: vec![0.0; n],
            zeta_next: vec![0.0; n],
        }
    }

    /// Number of envs E.
    pub(super) fn n_envs(&self) -> usize {
        self.zeta.n_envs()
    }

    /// The policy the envs act with.
    pub(super) fn policy(&self) -> &'a InferenceNet {
        self.policy
    }
}

impl ActingMemory for Belief<'_> {
    fn reset(&mut self, e: usize) {
        self.zeta.reset(e);
    }

    fn act(&mut self, obs: &[f32], out: &mut ActOut, _rngs: &mut [ChaCha8Rng]) -> Result<(), ModelError> {
        self.policy.act_step(obs, out)
    }

    fn zeta(&self, e: usize) -> &[f32] {
        self.zeta.row(e)
    }

    fn advance(&mut self, acted: Acted<'_>, rollout: &mut Rollout, t: usize) -> Result<(), ModelError> {
        let (n, e_len) = (self.zeta.n(), self.zeta.n_envs());
        self.psi.resize(e_len * n * n, 0.0);
        self.policy
            .transition_after_act(acted.act, acted.actions, &mut self.psi)?;
        for e in 0..e_len {
            let i = rollout.index(e, t);
            let psi = &self.psi[e * n * n..(e + 1) * n * n];
            rollout.psi[i * n * n..(i + 1) * n * n].copy_from_slice(psi);
            for (p, &lp) in self.pi_a.iter_mut().zip(&rollout.log_pi[i * n..(i + 1) * n]) {
                *p = lp.exp();
            }
            zeta_step(self.zeta.row(e), &self.pi_a, psi, &mut self.zeta_next);
            self.zeta.row_mut(e).copy_from_slice(&self.zeta_next);
        }
        Ok(())
    }

    fn values(&mut self, obs: &[f32], _truncated: Option<&[bool]>, out: &mut ActOut) -> Result<(), ModelError> {
        self.policy.act_step(obs, out)
    }

    fn into_state(self: Box<Self>) -> (Vec<f32>, Vec<f32>) {
        (self.zeta.into_vec(), Vec::new())
    }
}
