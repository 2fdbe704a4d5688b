//! The trajectory format: what an actor records per step (DESIGN §3) for one rollout.
//!
//! Env-major layout (`[e][t][..]`) so every environment stream is one contiguous slice per field,
//! which is what the backward pass ([`crate::option_math`]) walks. Actions are f32 (a discrete
//! action is its index) so discrete and continuous envs share one format.
use crate::option_math::StreamInputs;
use serde::{Deserialize, Serialize};

/// Sizes of one rollout.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RolloutShape {
    /// Environments (streams).
    pub n_envs: usize,
    /// Steps per stream.
    pub n_steps: usize,
    /// Options n.
    pub n_options: usize,
    /// f32s per raw observation.
    pub obs_dim: usize,
    /// f32s per action (1 for discrete).
    pub act_dim: usize,
}

impl RolloutShape {
    /// Steps in the whole rollout.
    pub fn len(&self) -> usize {
        self.n_envs * self.n_steps
    }

    /// True when the rollout holds no steps.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One rollout of `n_envs` streams × `n_steps` steps, with the behaviour policy's quantities.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rollout {
    /// Sizes.
    pub shape: RolloutShape,
    /// Raw observation s_t, E×T×obs_dim.
    pub obs: Vec<f32>,
    /// Action a_t, E×T×act_dim.
    pub actions: Vec<f32>,
    /// Reward r_t, E×T.
    pub reward: Vec<f32>,
    /// Episode terminated after step t, E×T.
    pub terminated: Vec<bool>,
    /// Episode truncated after step t, E×T.
    pub truncated: Vec<bool>,
    /// `terminated || truncated`, E×T (kept so the backward pass borrows it directly).
    pub done: Vec<bool>,
    /// Causal option distribution ζ_t, E×T×n.
    pub zeta: Vec<f32>,
    /// log π_θ(a_t | s_t, z), E×T×n.
    pub log_pi: Vec<f32>,
    /// π_ψ(z' | s_t, a_t, z), E×T×n×n.
    pub psi: Vec<f32>,
    /// V(s_t, z), E×T×n.
    pub value: Vec<f32>,
    /// Vnext_t[z'] as DESIGN §4: 0 if terminated, V(final_obs) if truncated, V_{t+1} inside,
    /// the bootstrap V(s_T) at the end. E×T×n.
    pub value_next: Vec<f32>,
    /// Weights version that produced this rollout.
    pub version: u64,
}

impl Rollout {
    /// A zeroed rollout of the given shape.
    pub fn new(shape: RolloutShape) -> Self {
        let (l, n) = (shape.len(), shape.n_options);
        Self {
            shape,
            obs: vec![0.0; l * shape.obs_dim],
            actions: vec![0.0; l * shape.act_dim],
            reward: vec![0.0; l],
            terminated: vec![false; l],
            truncated: vec![false; l],
            done: vec![false; l],
            zeta: vec![0.0; l * n],
            log_pi: vec![0.0; l * n],
            psi: vec![0.0; l * n * n],
            value: vec![0.0; l * n],
            value_next: vec![0.0; l * n],
            version: 0,
        }
    }

    /// Flat step index of (env, t).
    pub fn index(&self, env: usize, t: usize) -> usize {
        env * self.shape.n_steps + t
    }

    /// The backward-pass view of stream `env`.
    pub fn stream(&self, env: usize, gamma: f32, gae_lambda: f32) -> StreamInputs<'_, f32> {
        let (t_len, n) = (self.shape.n_steps, self.shape.n_options);
        let steps = env * t_len..(env + 1) * t_len;
        let per = |k: usize| steps.start * k..steps.end * k;
        StreamInputs {
            n,
            gamma,
            gae_lambda,
            zeta: &self.zeta[per(n)],
            log_pi: &self.log_pi[per(n)],
            psi: &self.psi[per(n * n)],
            reward: &self.reward[steps.clone()],
            done: &self.done[steps.clone()],
            value: &self.value[per(n)],
            value_next: &self.value_next[per(n)],
        }
    }
}
