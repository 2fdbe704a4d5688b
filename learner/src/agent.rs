//! The trainable state of the learner: parameters (candle VarMap), the model over them, Adam.
use anyhow::{Context, Result};
use soap_common::candle_nn::VarMap;
use soap_common::config::TrainConfig;
use soap_common::env::Space;
use soap_common::model::{InferenceNet, OptionPolicy, PolicySpec};
use soap_common::optim::{Adam, AdamConfig};

/// Parameters Θ = {θ, ψ} and φ, the model that reads them, and their optimiser.
pub struct Agent {
    /// Layer sizes and spaces; also what actors need to rebuild the network.
    pub spec: PolicySpec,
    /// Every parameter by stable name (`policy.*`, `value.*`, `transition.*`, `log_std`).
    pub varmap: VarMap,
    /// The candle model used for the losses.
    pub model: OptionPolicy,
    /// Adam (ε 1e-5, no weight decay) over the VarMap in sorted-name order.
    pub adam: Adam,
}

impl Agent {
    /// Fresh parameters initialised from `config.seed` (orthogonal, DESIGN §2).
    pub fn new(config: &TrainConfig, obs_space: Space, action_space: Space) -> Result<Self> {
        let spec = config.policy_spec(obs_space, action_space);
        spec.validate().context("invalid policy spec")?;
        let varmap = VarMap::new();
        let model = OptionPolicy::new(&spec, &varmap, config.seed).context("cannot build the option policy")?;
        let adam_config = AdamConfig { lr: config.ppo.learning_rate.initial(), eps: config.ppo.adam_eps, ..AdamConfig::default() };
        let adam = Adam::new(&varmap, adam_config).context("cannot build Adam")?;
        Ok(Self { spec, varmap, model, adam })
    }

    /// A plain-f32 copy of the current weights for acting.
    pub fn inference(&self) -> Result<InferenceNet> {
        InferenceNet::from_varmap(&self.spec, &self.varmap).context("cannot copy weights for acting")
    }
}
