//! [`RunSetup`]: what the run's config, received at registration, fixes for every slice.
use crate::failure::{fatal, Failure};
use crate::trust::PythonTrust;
use anyhow::anyhow;
use soap_common::config::TrainConfig;
use soap_common::model::PolicySpec;
use soap_envs::{make_env, Environment};
use soap_proto::RegisterReply;

/// What the run's config fixes for every slice: env, network shape, normalisation.
pub(crate) struct RunSetup {
    /// The run's config.
    pub(crate) config: TrainConfig,
    /// The network's shape.
    pub(crate) spec: PolicySpec,
    /// Width of a raw observation.
    pub(crate) obs_dim: usize,
    /// Steps per chunk.
    pub(crate) chunk_steps: usize,
}

impl RunSetup {
    /// The run the learner's `reply` describes, once `trust` allows the Python it names.
    pub(crate) fn new(reply: &RegisterReply, trust: &PythonTrust) -> Result<Self, Failure> {
        let wire = reply
            .config
            .clone()
            .ok_or_else(|| fatal(anyhow!("the learner sent no config")))?;
        let config = TrainConfig::try_from(wire).map_err(|e| fatal(anyhow!("the learner's config: {e}")))?;
        // Nothing the config names is imported before this actor agreed to run it.
        trust.check(&config).map_err(fatal)?;
        // The run's `gym:` imports and kwargs, for every env this actor builds.
        soap_envs::gym::configure(&config.gym);
        let probe = make_env(&config.env).map_err(fatal)?;
        let spec = config.policy_spec(probe.observation_space(), probe.action_space(), probe.image_shape());
        Ok(Self {
            obs_dim: probe.observation_space().raw_dim(),
            spec,
            config,
            chunk_steps: reply.chunk_steps as usize,
        })
    }
}

#[cfg(test)]
impl RunSetup {
    /// The setup of a native `env` with the config's defaults and `chunk_steps` steps a chunk.
    pub(crate) fn for_test(env: &str, chunk_steps: usize) -> Self {
        let config = soap_common::config::ConfigLayers::new()
            .flag("env", env)
            .flag("algo", "soap")
            .build()
            .expect("the defaults build");
        let probe = make_env(&config.env).expect("a native env");
        let spec = config.policy_spec(probe.observation_space(), probe.action_space(), probe.image_shape());
        RunSetup {
            obs_dim: probe.observation_space().raw_dim(),
            chunk_steps,
            spec,
            config,
        }
    }
}
