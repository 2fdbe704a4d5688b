//! Hyperparameters: one struct for the PPO machinery every algorithm shares, one for the option
//! model, the network ([`ModelParams`]), and the run-level [`TrainConfig`] that holds them.
//!
//! Defaults are Stable-Baselines3's PPO defaults (the paper's base implementation); the paper's
//! per-environment settings are layered on top by [`super::env_defaults`].
//!
//! Before the `[model]` section the one trunk width list was `ppo.net_arch`. Config files and
//! `--set` that still use it get an error naming the new key ([`super::ConfigLayers`]); a saved
//! config (a checkpoint's `state.json`) is read with it moved to `model.net_arch`, and with no
//! `[model]` section it gets the defaults, which is the network those runs trained.
use super::{Algo, ModelParams};
use crate::loss::{PpocBaseline, PpocVariant};
use crate::model::{Features, OptionCritic, PolicySpec};
use crate::optim::Schedule;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use soap_envs::gym::GymParams;
use soap_envs::Space;

/// PPO hyperparameters, named as SB3/rl-zoo name them so their config files translate 1:1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoParams {
    /// Adam step size: a constant ("3e-4") or rl-zoo's linear decay to 0 ("lin_3e-4").
    pub learning_rate: Schedule,
    /// Environments stepped together by one actor (SB3 `n_envs`).
    pub n_envs: usize,
    /// Steps per environment per rollout; one update consumes `n_steps × n_envs` steps.
    pub n_steps: usize,
    /// Minibatch size; a rollout smaller than this is one minibatch (as SB3 slices it).
    pub batch_size: usize,
    /// Passes over each rollout.
    pub n_epochs: usize,
    /// Discount factor γ.
    pub gamma: f64,
    /// GAE λ, also used by the option GAE of SOAP and PPOEM.
    pub gae_lambda: f64,
    /// PPO clip ε on the probability ratio (SOAP clips p_new into [(1−ε)p_old, (1+ε)p_old]).
    pub clip_range: Schedule,
    /// Normalise advantages per minibatch (SB3 `normalize_advantage`).
    pub norm_adv: bool,
    /// Entropy bonus coefficient.
    pub ent_coef: f64,
    /// Value loss coefficient.
    pub vf_coef: f64,
    /// Global gradient-norm clip.
    pub max_grad_norm: f64,
    /// Stop an update's epochs early when a minibatch's approx_kl exceeds 1.5 × this (SB3 semantics).
    pub target_kl: Option<f64>,
    /// Adam ε (PyTorch's default 1e-8 is what SB3 overrides to 1e-5).
    pub adam_eps: f64,
    /// Normalise observations and rewards as SB3's `VecNormalize` (rl-zoo's `normalize: true`,
    /// with the agent's γ for the reward's discounted return).
    pub normalize: bool,
    /// Initial value of the Gaussian heads' state-independent log σ (rl-zoo's `policy_kwargs`
    /// `log_std_init`; SB3's default 0). Ignored for discrete actions.
    pub log_std_init: f64,
}

impl Default for PpoParams {
    fn default() -> Self {
        Self {
            learning_rate: Schedule::Constant(3e-4),
            n_envs: 1,
            n_steps: 2048,
            batch_size: 64,
            n_epochs: 10,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip_range: Schedule::Constant(0.2),
            norm_adv: true,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: None,
            adam_eps: 1e-5,
            normalize: false,
            log_std_init: 0.0,
        }
    }
}

/// The option model of SOAP and PPOEM (ignored by PPO, which has exactly one option).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptionParams {
    /// Number of discrete options n (the paper uses 4).
    pub n_options: usize,
    /// Width of the transition model's feature mixer.
    pub transition_width: usize,
    /// Depth L of the transition model's feature mixer.
    pub transition_depth: usize,
    /// Offset b_g added to the switch gate's logit, `g = σ(Linear(m) + b_g)` (ARCHITECTURE.md, "The option policy
    /// network").
    /// The paper's code uses −1 (the gate starts near 0.27); a more negative offset makes options
    /// stickier at initialisation, so a cue latched at the start of a long corridor survives more
    /// steps before the transition has learnt to hold it.
    pub switch_bias: f64,
    /// Multiplier of the learning rate for π_ψ's own parameters (`transition.*`: its trunk, the
    /// feature mixer, the switch gate and the switch targets), SOAP and PPOEM only; 1 (the paper's
    /// one rate for every parameter) by default. π_ψ learns which option a cue routes ζ into
    /// (Eq. 6's ζ recursion); the options' answers are learnt by the policy heads at the base rate.
    /// docs/results/soap-seed-search.md, "A learning rate of its own for π_ψ".
    pub transition_lr_scale: f64,
    /// Which PPOC `--algo ppoc` trains: `authors` (default), the authors' final code, or
    /// `soap-rl`, this project's variant (one shared termination β(s), the next option drawn
    /// after acting, per-option GAE, the option-critic baseline for π_Ω). docs/comparison-algorithms.md, "PPOC and
    /// DAC".
    pub ppoc_variant: PpocVariant,
    /// The soap-rl PPOC variant's option-policy baseline: `state` (V_Ω(s), the option-critic's;
    /// default) or `option` (V(s, z_t)). Not read by the authors' PPOC. docs/comparison-algorithms.md, "The
    /// option-critic losses".
    pub ppoc_baseline: PpocBaseline,
}

impl Default for OptionParams {
    fn default() -> Self {
        Self {
            n_options: 4,
            transition_width: 128,
            transition_depth: 2,
            switch_bias: crate::model::spec::DEFAULT_SWITCH_BIAS,
            transition_lr_scale: 1.0,
            ppoc_variant: PpocVariant::Authors,
            ppoc_baseline: PpocBaseline::State,
        }
    }
}

/// Everything one training run needs, validated.
///
/// (De)serialised through the derive on `remote = "Self"` (inherent `serialize`/`deserialize`)
/// so that the trait impl below can upgrade the pre-`[model]` form first.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", deny_unknown_fields)]
pub struct TrainConfig {
    /// Environment id (`corridor-l20`, `CartPole-v1`, ...).
    pub env: String,
    /// Algorithm.
    pub algo: Algo,
    /// Environment steps to train for (summed over all envs), as SB3's `total_timesteps`.
    pub total_steps: u64,
    /// Seed of parameters, environments and sampling.
    pub seed: u64,
    /// PPO machinery.
    #[serde(default)]
    pub ppo: PpoParams,
    /// Option model.
    #[serde(default)]
    pub options: OptionParams,
    /// Network widths, activation and initialisation.
    #[serde(default)]
    pub model: ModelParams,
    /// What a `gym:` env needs besides its id (imports, `make` kwargs); empty otherwise.
    #[serde(default, skip_serializing_if = "GymParams::is_empty")]
    pub gym: GymParams,
}

/// Where `model.net_arch` lived before the `[model]` section.
pub const LEGACY_NET_ARCH: &str = "ppo.net_arch";

impl Serialize for TrainConfig {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        TrainConfig::serialize(self, serializer)
    }
}

impl<'de> Deserialize<'de> for TrainConfig {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut value = serde_json::Value::deserialize(deserializer)?;
        let legacy = value
            .get_mut("ppo")
            .and_then(|p| p.as_object_mut())
            .and_then(|p| p.remove("net_arch"));
        if let (Some(widths), Some(root)) = (legacy, value.as_object_mut()) {
            let model = root
                .entry("model")
                .or_insert_with(|| serde_json::Value::Object(Default::default()));
            match model.as_object_mut() {
                Some(m) if !m.contains_key("net_arch") => {
                    m.insert("net_arch".into(), widths);
                }
                _ => {
                    return Err(D::Error::custom(format!(
                        "{LEGACY_NET_ARCH} is now model.net_arch; set only that"
                    )))
                }
            }
        }
        TrainConfig::deserialize(value).map_err(D::Error::custom)
    }
}

impl TrainConfig {
    /// Options the model really has: n for the option algorithms, 1 for PPO.
    pub fn n_options(&self) -> usize {
        if self.algo.uses_options() {
            self.options.n_options
        } else {
            1
        }
    }

    /// The network this config trains for the given spaces; the learner and every actor build
    /// it from the same config, so their weights line up by name and shape. Image
    /// observations (`image` = `[C, H, W]`, [`soap_envs::Environment::image_shape`]) get a
    /// NatureCNN in front of the trunks, as SB3's CnnPolicy (the paper's Atari policy).
    pub fn policy_spec(&self, obs_space: Space, action_space: Space, image: Option<[usize; 3]>) -> PolicySpec {
        let mut spec = PolicySpec::new(self.n_options(), obs_space, action_space);
        if let Some(shape) = image {
            spec.features = Features::NatureCnn { shape };
        }
        let arch = &self.model.net_arch;
        spec.pi_hidden = arch.pi.clone();
        spec.vf_hidden = arch.vf.clone();
        spec.transition_hidden = arch.transition.clone();
        spec.activation = self.model.activation;
        spec.ortho_init = self.model.ortho_init;
        spec.action_head_gain = self.model.action_head_gain;
        spec.transition_width = self.options.transition_width;
        spec.transition_depth = self.options.transition_depth;
        spec.with_transition = self.algo.uses_transition();
        spec.option_critic = match self.algo {
            Algo::Ppoc => Some(match self.options.ppoc_variant {
                PpocVariant::Authors => OptionCritic::Ppoc,
                PpocVariant::SoapRl => OptionCritic::PpocSharedBeta,
            }),
            Algo::Dac => Some(OptionCritic::Dac),
            Algo::Soap | Algo::Ppoem | Algo::Ppo | Algo::PpoLstm => None,
        };
        spec.switch_bias = self.options.switch_bias;
        if self.algo.is_recurrent() {
            spec.lstm_hidden_size = self.model.lstm_hidden_size;
            spec.critic_lstm = self.model.enable_critic_lstm;
        }
        spec
    }

    /// Steps one rollout (= one update) consumes.
    pub fn rollout_steps(&self) -> usize {
        self.ppo.n_steps * self.ppo.n_envs
    }

    /// Minibatch size actually used: SB3 slices `batch_size` chunks out of the rollout, so a
    /// rollout smaller than `batch_size` becomes one minibatch.
    pub fn minibatch_size(&self) -> usize {
        self.ppo.batch_size.min(self.rollout_steps())
    }

    /// Checks what serde cannot: positive sizes, probabilities and coefficients in range, and
    /// keys that only some algorithms read; the first problem found is named.
    pub fn validate(&self) -> Result<(), String> {
        self.validate_ppo()?;
        self.validate_options()?;
        self.validate_model()?;
        if self.total_steps == 0 {
            return Err("total_steps must be at least 1".into());
        }
        self.gym.validate()
    }

    /// The sizes, the discount and λ, and the loss and optimiser coefficients.
    fn validate_ppo(&self) -> Result<(), String> {
        let p = &self.ppo;
        let positive = [
            ("ppo.n_envs", p.n_envs),
            ("ppo.n_steps", p.n_steps),
            ("ppo.batch_size", p.batch_size),
            ("ppo.n_epochs", p.n_epochs),
            ("options.n_options", self.options.n_options),
            ("options.transition_width", self.options.transition_width),
            ("options.transition_depth", self.options.transition_depth),
        ];
        if let Some((name, _)) = positive.iter().find(|(_, v)| *v == 0) {
            return Err(format!("{name} must be at least 1"));
        }
        if let Some((key, widths)) = self.model.net_arch.invalid() {
            return Err(format!(
                "{key} must be a list of positive widths (empty: no hidden layer), got {widths:?}"
            ));
        }
        for (name, v) in [("ppo.gamma", p.gamma), ("ppo.gae_lambda", p.gae_lambda)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("{name} must be in [0, 1], got {v}"));
            }
        }
        for (name, v) in [
            ("ppo.ent_coef", p.ent_coef),
            ("ppo.vf_coef", p.vf_coef),
            ("ppo.max_grad_norm", p.max_grad_norm),
            ("ppo.adam_eps", p.adam_eps),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} must be a finite non-negative number, got {v}"));
            }
        }
        Ok(())
    }

    /// The option keys: the switch bias, π_ψ's learning-rate scale and PPOC's baseline.
    fn validate_options(&self) -> Result<(), String> {
        let bias = self.options.switch_bias;
        if !(bias.is_finite() && bias.abs() <= 20.0) {
            return Err(format!(
                "options.switch_bias must be a finite number in [-20, 20], got {bias}"
            ));
        }
        let scale = self.options.transition_lr_scale;
        if !(scale.is_finite() && scale > 0.0 && scale <= 100.0) {
            return Err(format!("options.transition_lr_scale must be in (0, 100], got {scale}"));
        }
        if scale != 1.0 && !self.algo.uses_transition() {
            return Err(format!(
                "options.transition_lr_scale scales the transition model π_ψ, which {} does not have \
                 (soap and ppoem do)",
                self.algo
            ));
        }
        if self.options.ppoc_baseline != PpocBaseline::State
            && !(self.algo == Algo::Ppoc && self.options.ppoc_variant == PpocVariant::SoapRl)
        {
            return Err(format!(
                "options.ppoc_baseline sets the option-policy baseline of the soap-rl PPOC variant \
                 (--algo ppoc with options.ppoc_variant = \"soap-rl\"), not of {} with variant {}",
                self.algo,
                self.options.ppoc_variant.as_str()
            ));
        }
        Ok(())
    }

    /// The action head, the Gaussian's initial log std, the KL stop and the LSTM width.
    fn validate_model(&self) -> Result<(), String> {
        let p = &self.ppo;
        let gain = self.model.action_head_gain;
        if !(gain.is_finite() && gain > 0.0 && gain <= 100.0) {
            return Err(format!("model.action_head_gain must be in (0, 100], got {gain}"));
        }
        if !p.log_std_init.is_finite() {
            return Err(format!("ppo.log_std_init must be finite, got {}", p.log_std_init));
        }
        if let Some(kl) = p.target_kl {
            if !(kl.is_finite() && kl > 0.0) {
                return Err(format!("ppo.target_kl must be positive, got {kl}"));
            }
        }
        if self.algo.is_recurrent() && self.model.lstm_hidden_size == 0 {
            return Err("model.lstm_hidden_size must be at least 1 for ppo-lstm".into());
        }
        Ok(())
    }
}
