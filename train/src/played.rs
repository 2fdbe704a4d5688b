//! A run's checkpoint as a policy to play, for the commands that play one (`learner eval`,
//! `learner inspect`): the saved config, the network built from it, and the frozen observation
//! statistics of a normalised run.
use crate::checkpoint;
use anyhow::{Context, Result};
use soap_common::candle_core::Tensor;
use soap_common::config::TrainConfig;
use soap_common::model::{InferenceNet, PolicySpec};
use soap_common::normalize::{NormStats, VecNormalize};
use soap_envs::{make_env, Environment};
use std::collections::HashMap;
use std::path::Path;

/// A run's checkpoint as a playable policy: its config, the network and its frozen
/// observation statistics.
pub struct Checkpointed {
    /// The run's config, as saved with the checkpoint.
    pub config: TrainConfig,
    /// The network's spec, from the config and the env's spaces.
    pub spec: PolicySpec,
    /// The checkpoint's parameters by name.
    pub params: HashMap<String, Tensor>,
    /// The network in plain f32, as actors run it.
    pub policy: InferenceNet,
    /// The run's observation statistics, frozen (SB3's `VecNormalize.training = False`).
    pub normalizer: Option<VecNormalize>,
}

/// A one-env normaliser holding a run's statistics `stats`, to play with (frozen: evaluation
/// never updates it), for observations of `obs_dim` values and the run's discount `gamma`. The
/// one way a checkpoint and the evaluations during training ([`crate::evaluation`]) build it,
/// so both normalise the same observations alike.
pub fn frozen_normalizer(stats: &NormStats, obs_dim: usize, gamma: f64) -> VecNormalize {
    let mut norm = VecNormalize::new(obs_dim, 1, gamma);
    stats.install(&mut norm);
    norm
}

/// Loads the checkpoint in `run_dir` as a policy to play.
pub fn load_policy(run_dir: &Path) -> Result<Checkpointed> {
    let loaded = checkpoint::load(run_dir)?;
    let config = loaded.state.config.clone();
    // A `gym:` run's envs need its imports and kwargs.
    soap_envs::gym::configure(&config.gym);
    let probe = make_env(&config.env)?;
    let spec = config.policy_spec(probe.observation_space(), probe.action_space(), probe.image_shape());
    let policy = InferenceNet::from_tensors(&spec, &loaded.params)
        .context("the checkpoint does not fit its config's network")?;
    // The run's statistics, frozen (from the collector of an in-process run or the learner's
    // merged statistics of a distributed one).
    let normalizer = loaded
        .state
        .normalizer()
        .map(|stats| frozen_normalizer(&stats, probe.observation_space().raw_dim(), config.ppo.gamma));
    Ok(Checkpointed {
        config,
        spec,
        params: loaded.params,
        policy,
        normalizer,
    })
}
