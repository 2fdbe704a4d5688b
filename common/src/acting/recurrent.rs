//! The acting memory of `ppo-lstm` (docs/comparison-algorithms.md, "Recurrent acting and
//! state0"): each env's LSTM state `[h_pi, c_pi, h_vf, c_vf]` (or `[h_pi, c_pi]`), the state
//! its next step feeds in, zeroed at an episode start (sb3-contrib multiplies the state by
//! 1 − episode_start before the step). Its one option keeps the belief ζ of [`Belief`].
use rand_chacha::ChaCha8Rng;

use super::belief::Belief;
use super::memory::{Acted, ActingMemory};
use crate::model::{ActOut, InferenceNet, ModelError};
use crate::trajectory::Rollout;

/// The LSTM states of the envs, next to their (one-option) ζ.
pub(super) struct Recurrent<'a> {
    belief: Belief<'a>,
    /// f32s per env's state.
    dim: usize,
    /// E × dim.
    state: Vec<f32>,
    /// The states of the truncated envs, and their final-observation values.
    final_state: Vec<f32>,
}

impl<'a> Recurrent<'a> {
    /// The LSTM states `state` (E × `dim`; every env at the zero state when it has another
    /// length, as on a first recurrent rollout) beside `belief`.
    pub(super) fn new(belief: Belief<'a>, dim: usize, mut state: Vec<f32>) -> Self {
        let len = belief.n_envs() * dim;
        if state.len() != len {
            state = vec![0.0; len];
        }
        Recurrent {
            belief,
            dim,
            state,
            final_state: Vec::new(),
        }
    }

    fn policy(&self) -> &'a InferenceNet {
        self.belief.policy()
    }
}

impl ActingMemory for Recurrent<'_> {
    fn reset(&mut self, e: usize) {
        self.belief.reset(e);
        self.state[e * self.dim..(e + 1) * self.dim].fill(0.0);
    }

    fn record_start(&self, state0: &mut Vec<f32>) {
        state0.extend_from_slice(&self.state);
    }

    fn act(&mut self, obs: &[f32], out: &mut ActOut, _rngs: &mut [ChaCha8Rng]) -> Result<(), ModelError> {
        self.policy().act_recurrent(obs, &mut self.state, out)
    }

    fn zeta(&self, e: usize) -> &[f32] {
        self.belief.zeta(e)
    }

    fn advance(&mut self, acted: Acted<'_>, rollout: &mut Rollout, t: usize) -> Result<(), ModelError> {
        self.belief.advance(acted, rollout, t)
    }

    /// The critic LSTM stepped from a copy of each env's state: at a truncated episode's final
    /// observation the state that saw its steps, not yet reset (sb3-contrib bootstraps a
    /// timeout from the current LSTM states).
    fn values(&mut self, obs: &[f32], truncated: Option<&[bool]>, out: &mut ActOut) -> Result<(), ModelError> {
        let (d, policy) = (self.dim, self.policy());
        match truncated {
            Some(truncated) => {
                self.final_state.clear();
                for e in (0..truncated.len()).filter(|&e| truncated[e]) {
                    self.final_state.extend_from_slice(&self.state[e * d..(e + 1) * d]);
                }
                out.values.resize(self.final_state.len() / d, 0.0);
                policy.values_recurrent(obs, &self.final_state, &mut out.values)?;
            }
            None => {
                out.values.resize(self.belief.n_envs(), 0.0);
                policy.values_recurrent(obs, &self.state, &mut out.values)?;
            }
        }
        Ok(())
    }

    fn into_state(self: Box<Self>) -> (Vec<f32>, Vec<f32>) {
        let (zeta, _) = Box::new(self.belief).into_state();
        (zeta, self.state)
    }
}
