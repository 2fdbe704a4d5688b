//! The trainable state of the learner: the flat parameter buffer, the candle model whose
//! variables are a view of it, and Adam.
use anyhow::{Context, Result};
use soap_common::candle_core::{DType, Device};
use soap_common::candle_nn::VarMap;
use soap_common::config::TrainConfig;
use soap_common::model::layout::{LOG_STD, TRANSITION};
use soap_common::model::{InferenceNet, OptionPolicy, PolicySpec};
use soap_common::optim::{Adam, AdamConfig, FlatParams};
use soap_envs::Space;

/// Parameters Θ = {θ, ψ} and φ, the model that reads them, and their optimiser.
pub struct Agent {
    /// Layer sizes and spaces; also what actors need to rebuild the network.
    pub spec: PolicySpec,
    /// The candle variables by stable name (`policy.*`, `value.*`, `transition.*`,
    /// `log_std`): a view of [`Agent::params`], written after every step.
    pub varmap: VarMap,
    /// The candle model used for the candle path's losses.
    pub model: OptionPolicy,
    /// Every parameter in one buffer, sorted by name: the canonical copy.
    pub params: FlatParams,
    /// Adam (ε 1e-5, no weight decay) over that buffer.
    pub adam: Adam,
}

impl Agent {
    /// Fresh parameters initialised from `config.seed` (orthogonal, ARCHITECTURE.md, "The option policy network"), for
    /// an env with these spaces (`image`: its [`soap_envs::Environment::image_shape`]).
    pub fn new(config: &TrainConfig, obs_space: Space, action_space: Space, image: Option<[usize; 3]>) -> Result<Self> {
        Self::new_on(config, obs_space, action_space, image, &Device::Cpu)
    }

    /// As [`Agent::new`] with the parameters on `device` (ARCHITECTURE.md, "CUDA"); the same seed
    /// gives the same initial parameters on every device.
    pub fn new_on(
        config: &TrainConfig,
        obs_space: Space,
        action_space: Space,
        image: Option<[usize; 3]>,
        device: &Device,
    ) -> Result<Self> {
        let spec = config.policy_spec(obs_space, action_space, image);
        spec.validate().context("invalid policy spec")?;
        let varmap = VarMap::new();
        let model = OptionPolicy::new_on(&spec, &varmap, config.seed, DType::F32, device)
            .context("cannot build the option policy")?;
        init_log_std(&varmap, config.ppo.log_std_init)?;
        let adam_config = AdamConfig {
            lr: config.ppo.learning_rate.initial(),
            eps: config.ppo.adam_eps,
            ..AdamConfig::default()
        };
        let params = FlatParams::new(&varmap).context("cannot lay out the parameters")?;
        let mut adam = Adam::new(&params, adam_config);
        let scale = config.options.transition_lr_scale;
        if scale != 1.0 && adam.scale_lr(&format!("{TRANSITION}."), scale) == 0 {
            anyhow::bail!("options.transition_lr_scale is set but this model has no transition parameters");
        }
        Ok(Self {
            spec,
            varmap,
            model,
            params,
            adam,
        })
    }

    /// The current parameters as safetensors bytes (sorted by name: equal weights, equal bytes),
    /// the form weights travel in to actors.
    pub fn weights_bytes(&self) -> Result<Vec<u8>> {
        Ok(soap_proto::weights::encode(&self.params.tensors()?)?)
    }

    /// A plain-f32 copy of the current weights for acting.
    pub fn inference(&self) -> Result<InferenceNet> {
        InferenceNet::from_varmap(&self.spec, &self.varmap).context("cannot copy weights for acting")
    }
}

/// Sets every entry of the Gaussian heads' `log_std` to `value` (rl-zoo's `log_std_init`); a
/// no-op for discrete actions. A constant, so the seeded initialisation of the rest is unchanged.
fn init_log_std(varmap: &VarMap, value: f64) -> Result<()> {
    let vars = varmap
        .data()
        .lock()
        .map_err(|_| anyhow::anyhow!("parameter map poisoned"))?;
    if let Some(var) = vars.get(LOG_STD) {
        let init = (var.as_tensor().zeros_like()? + value)?;
        var.set(&init).context("cannot set log_std_init")?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use soap_common::config::ConfigLayers;

    #[test]
    fn log_std_init_sets_the_gaussian_heads() {
        let config = ConfigLayers::new()
            .flag("env", "CartPole-v1")
            .set("ppo.log_std_init=-2")
            .unwrap()
            .build()
            .unwrap();
        let boxed = |d: usize| Space::Box {
            low: vec![-1.0; d],
            high: vec![1.0; d],
        };
        let agent = Agent::new(&config, boxed(3), boxed(2), None).unwrap();
        let log_std = agent
            .model
            .log_std()
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        assert_eq!(log_std, vec![-2.0; 4 * 2]);
        assert_eq!(agent.inference().unwrap().spec().n_options, 4);
    }

    /// `options.transition_lr_scale` reaches Adam as the rate of π_ψ's variables and of no other.
    #[test]
    fn transition_lr_scale_scales_only_the_transition_model() {
        let config = ConfigLayers::new()
            .flag("env", "corridor-l20")
            .set("options.transition_lr_scale=2.5")
            .unwrap()
            .build()
            .unwrap();
        let agent = Agent::new(&config, Space::Discrete(4), Space::Discrete(2), None).unwrap();
        let adam = &agent.adam;
        let mut kinds = (0, 0);
        for (name, scale) in adam.names().zip(adam.lr_scales()) {
            if name.starts_with("transition.") {
                assert_eq!(*scale, 2.5, "{name}");
                kinds.0 += 1;
            } else {
                assert_eq!(*scale, 1.0, "{name}");
                kinds.1 += 1;
            }
        }
        assert!(kinds.0 > 0 && kinds.1 > 0, "{kinds:?}");
    }
}
