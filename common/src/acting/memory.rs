//! An algorithm's acting memory: what each env carries from one step to the next besides its
//! observation, and how [`super::Collector::collect`] reads and advances it. SOAP, PPOEM and
//! PPO carry the causal option belief ζ ([`super::belief`]), PPOC and DAC a committed option
//! ([`super::sampled_option`]), `ppo-lstm` its LSTM state ([`super::recurrent`]).
//!
//! The state itself (ζ, the LSTM states) is the collector's, checkpointed with it; a memory holds
//! it for the length of one rollout.
use rand_chacha::ChaCha8Rng;

use super::belief::Belief;
use super::recurrent::Recurrent;
use super::sampled_option::SampledOption;
use crate::model::{ActOut, InferenceNet, ModelError};
use crate::trajectory::Rollout;

/// One algorithm's acting memory over a collector's envs.
pub(super) trait ActingMemory {
    /// Env `e` starts an episode: after a done step, or a bridged env restored from a checkpoint.
    fn reset(&mut self, e: usize);

    /// What the rollout's streams start from, appended to `state0` (E × the spec's
    /// `chunk_state_dim`); nothing by default, when the learner needs none.
    fn record_start(&self, _state0: &mut Vec<f32>) {}

    /// The forward pass at the envs' observations `obs` into `out`, then what each env acts
    /// with (a sampled option is drawn with its env's RNG in `rngs`); a recurrent memory
    /// advances its state through the pass.
    fn act(&mut self, obs: &[f32], out: &mut ActOut, rngs: &mut [ChaCha8Rng]) -> Result<(), ModelError>;

    /// Env `e`'s ζ (n): what the rollout records and the action is sampled with.
    fn zeta(&self, e: usize) -> &[f32];

    /// Vnext of env `e`'s previous step, which its current state continues, from the values
    /// `values` (n) at the current state: by default those values.
    fn arrival(&self, _e: usize, values: &[f32], dst: &mut [f32]) {
        dst.copy_from_slice(values);
    }

    /// After step `t` was sampled: records Ψ_t into `rollout` and moves every env's memory on
    /// to step t+1.
    fn advance(&mut self, acted: Acted<'_>, rollout: &mut Rollout, t: usize) -> Result<(), ModelError>;

    /// The values at `obs` into `out`, for bootstrapping, the memory unchanged: the final
    /// observations of the envs `truncated` marks, or with `None` every env's current one.
    fn values(&mut self, obs: &[f32], truncated: Option<&[bool]>, out: &mut ActOut) -> Result<(), ModelError>;

    /// Vnext from the `j`-th observation of the last [`ActingMemory::values`] (`truncated`: a
    /// truncated episode's final observation): by default its values V(s', ·).
    fn bootstrap(&mut self, out: &ActOut, j: usize, _truncated: bool, dst: &mut [f32]) {
        let n = dst.len();
        dst.copy_from_slice(&out.values[j * n..(j + 1) * n]);
    }

    /// The collector's state back: ζ (E×n) and the LSTM states (E × state_dim, empty for a
    /// feed-forward policy).
    fn into_state(self: Box<Self>) -> (Vec<f32>, Vec<f32>);
}

/// A step just sampled, for [`ActingMemory::advance`].
pub(super) struct Acted<'a> {
    /// The forward pass it was sampled from.
    pub act: &'a ActOut,
    /// The actions (E × act_dim).
    pub actions: &'a [f32],
    /// The envs' sampling RNGs.
    pub rngs: &'a mut [ChaCha8Rng],
}

/// ζ per env (E×n): the belief of SOAP and PPOEM, or PPOC's and DAC's committed option.
pub(super) struct Zetas {
    n: usize,
    values: Vec<f32>,
}

impl Zetas {
    /// `values` (E×n) over `n` options.
    pub(super) fn new(n: usize, values: Vec<f32>) -> Self {
        Zetas { n, values }
    }

    /// Number of options n.
    pub(super) fn n(&self) -> usize {
        self.n
    }

    /// Number of envs E.
    pub(super) fn n_envs(&self) -> usize {
        self.values.len() / self.n
    }

    /// Env `e`'s ζ.
    pub(super) fn row(&self, e: usize) -> &[f32] {
        &self.values[e * self.n..(e + 1) * self.n]
    }

    /// Env `e`'s ζ, to write.
    pub(super) fn row_mut(&mut self, e: usize) -> &mut [f32] {
        &mut self.values[e * self.n..(e + 1) * self.n]
    }

    /// Every env's ζ in order.
    pub(super) fn rows(&self) -> std::slice::ChunksExact<'_, f32> {
        self.values.chunks_exact(self.n)
    }

    /// Env `e` starts an episode: ζ = 1/n.
    pub(super) fn reset(&mut self, e: usize) {
        let n = self.n;
        self.row_mut(e).fill(1.0 / n as f32);
    }

    /// The values, E×n.
    pub(super) fn into_vec(self) -> Vec<f32> {
        self.values
    }
}

/// The acting memory of `policy`'s algorithm for `n` options, holding the collector's `zeta`
/// (E×n) and, for a recurrent policy, its LSTM states `lstm` (every env at the zero state when
/// they do not fit the policy yet).
pub(super) fn memory_of<'a>(
    policy: &'a InferenceNet,
    n: usize,
    zeta: Vec<f32>,
    lstm: Vec<f32>,
) -> Box<dyn ActingMemory + 'a> {
    let zeta = Zetas::new(n, zeta);
    if policy.is_recurrent() {
        let belief = Belief::new(policy, zeta);
        Box::new(Recurrent::new(belief, policy.spec().state_dim(), lstm))
    } else if let Some(kind) = policy.spec().option_critic {
        Box::new(SampledOption::new(policy, kind, zeta))
    } else {
        Box::new(Belief::new(policy, zeta))
    }
}
