//! The option-policy specification (ARCHITECTURE.md, "The option policy network"): n options, the spaces, and the
//! layer sizes of
//! `p_Θ(a, z' | s, z) = π_θ(a | s, z) · π_ψ(z' | s, a, z)` and `V_φ(s, z)`.
//!
//! Derived sizes (feature width, action-head width, action-embedding width) are computed here
//! once, so the candle model and the plain-f32 inference mirror cannot disagree on them.
//!
//! A spec serialised before the trunks had separate widths (one `hidden` list) is rejected by
//! `deny_unknown_fields` with an error naming `hidden`; no checkpoint stores a spec (they store
//! the run's `TrainConfig`, which reads its older form, see `config::params`).

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::activation::Activation;
use super::init::ACTION_HEAD_GAIN;
use soap_envs::Space;

/// Default offset added to the switch-gate logit so that switching starts unlikely
/// (σ(−1) ≈ 0.27), as in the paper's code; `options.switch_bias` overrides it (ARCHITECTURE.md,
/// "The option policy network").
pub const DEFAULT_SWITCH_BIAS: f64 = -1.0;

/// Which option-critic algorithm the heads serve: the width of β and how acting draws and
/// bootstraps the sampled option (docs/comparison-algorithms.md, "Acting with a sampled option").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OptionCritic {
    /// PPOC as the authors' final code runs it: β(s, z) per option; z_t is drawn at s_t from
    /// z_{t−1} (a forced switch where an episode starts) and acted with; a truncated episode's
    /// bootstrap goes through β(s', z) without a forced switch.
    Ppoc,
    /// This project's PPOC variant (`options.ppoc_variant = "soap-rl"`): one β(s) for every
    /// option, and z_{t+1} drawn at s_t after acting.
    PpocSharedBeta,
    /// DAC: as [`OptionCritic::Ppoc`], but its high policy also switches for sure in the
    /// bootstrap after a truncated episode (the authors pass the done flags as episode starts).
    Dac,
}

impl OptionCritic {
    /// Outputs of the β layer for n options.
    pub fn width(self, n: usize) -> usize {
        match self {
            OptionCritic::PpocSharedBeta => 1,
            OptionCritic::Ppoc | OptionCritic::Dac => n,
        }
    }

    /// Whether z_t is drawn at s_t from z_{t−1} before acting (PPOC, DAC), so the learner needs
    /// z_{−1} of each stream (`state0`); false for the variant that draws z_{t+1} after acting.
    pub fn draws_before_acting(self) -> bool {
        self != OptionCritic::PpocSharedBeta
    }

    /// Whether the bootstrap after a truncated episode forces a switch (every row of H' is
    /// π_Ω(·|s')), as DAC's high policy does at an episode start.
    pub fn forced_switch_after_truncation(self) -> bool {
        self == OptionCritic::Dac
    }
}

/// Everything that fixes the shape of an option policy; a restored learner or a fresh actor
/// rebuilds exactly the same layers from it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicySpec {
    /// Number of options `n` (paper: 4; 1 reduces SOAP to PPO).
    pub n_options: usize,
    /// Observation space; discrete observations are one-hot encoded into features.
    pub obs_space: Space,
    /// Action space: `Discrete` → per-option categorical, `Box` → per-option diagonal Gaussian.
    pub action_space: Space,
    /// Widths of the sub-policy trunk of π_θ (SB3 MlpPolicy: `[64, 64]`; rl-zoo's `net_arch.pi`).
    pub pi_hidden: Vec<usize>,
    /// Widths of the option-value trunk of V_φ (rl-zoo's `net_arch.vf`).
    pub vf_hidden: Vec<usize>,
    /// Widths of the transition trunk of π_ψ (the paper's code uses `net_arch.pi` for it).
    pub transition_hidden: Vec<usize>,
    /// Nonlinearity of the three trunks and of the transition feature mixer.
    pub activation: Activation,
    /// Orthogonal init with SB3's gains (true) or PyTorch's default `nn.Linear` init (false).
    pub ortho_init: bool,
    /// Orthogonal gain of the action head (`model.action_head_gain`, SB3's 0.01).
    #[serde(default = "default_action_head_gain")]
    pub action_head_gain: f64,
    /// Width of each feature-mixer layer of the transition model (128).
    pub transition_width: usize,
    /// Number of feature-mixer layers `L` of the transition model (2).
    pub transition_depth: usize,
    /// Whether the transition model π_ψ exists (false for plain PPO: π_ψ is then the identity).
    pub with_transition: bool,
    /// Offset b_g of the switch gate's logit, `g = σ(Linear(m) + b_g)` (`options.switch_bias`).
    #[serde(default = "default_switch_bias")]
    pub switch_bias: f64,
    /// The option-critic heads π_Ω(z|s) and β of PPOC and DAC, and the algorithm they serve, on a
    /// trunk of the `transition_hidden` widths (docs/comparison-algorithms.md, "The option-critic network"); `None`
    /// for the other
    /// algorithms.
    #[serde(default)]
    pub option_critic: Option<OptionCritic>,
    /// Hidden size H of the actor and critic LSTMs between the features and the trunks
    /// (`ppo-lstm`, docs/comparison-algorithms.md, "PPO-LSTM"); 0 for the feed-forward networks.
    #[serde(default)]
    pub lstm_hidden_size: usize,
    /// Whether the critic of a recurrent network has its own LSTM (sb3-contrib's
    /// `enable_critic_lstm`); without it the critic is a linear layer from the features to H.
    #[serde(default = "default_critic_lstm")]
    pub critic_lstm: bool,
    /// How observations become the trunks' input: flattened (MlpPolicy) or a NatureCNN shared
    /// by every head (CnnPolicy, image observations).
    #[serde(default)]
    pub features: Features,
}

/// The features extractor in front of the trunks (SB3's `features_extractor_class`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Features {
    /// The raw observation, discrete ones one-hot (SB3's `FlattenExtractor`, MlpPolicy).
    #[default]
    Flatten,
    /// [`NatureCnn`](super::nature_cnn::NatureCnn) over `[C, H, W]` frames with values 0..=255
    /// (SB3's `NatureCNN`, CnnPolicy), 512 features.
    NatureCnn {
        /// Channels (stacked frames), height, width of one observation.
        shape: [usize; 3],
    },
}

fn default_switch_bias() -> f64 {
    DEFAULT_SWITCH_BIAS
}

fn default_action_head_gain() -> f64 {
    ACTION_HEAD_GAIN
}

fn default_critic_lstm() -> bool {
    true
}

/// How actions are represented, derived from [`PolicySpec::action_space`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActionKind {
    /// `k` discrete actions; a raw action is its index.
    Discrete(usize),
    /// A `dim`-dimensional real action vector.
    Continuous(usize),
}

/// Errors building a model or its inference mirror; inputs come from configs and checkpoints.
#[derive(Debug, Error)]
pub enum ModelError {
    /// The spec cannot describe a network (zero options, empty spaces, zero widths, ...).
    #[error("invalid policy spec: {0}")]
    InvalidSpec(String),
    /// A parameter the spec requires is absent from the weights.
    #[error("missing parameter {0:?}")]
    MissingParam(String),
    /// A parameter has a different shape than the spec implies.
    #[error("parameter {name:?} has shape {got:?}, expected {expected:?}")]
    ParamShape {
        /// Checkpoint key of the parameter.
        name: String,
        /// Shape implied by the spec.
        expected: Vec<usize>,
        /// Shape found in the weights.
        got: Vec<usize>,
    },
    /// An input buffer's length does not match the spec.
    #[error("{what}: got {got} values, expected a multiple of {per_sample}")]
    InputLen {
        /// Which input (observations, actions, output buffer).
        what: &'static str,
        /// Length received.
        got: usize,
        /// Values per sample the spec implies.
        per_sample: usize,
    },
    /// An error from candle while reading the weights.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

impl PolicySpec {
    /// A spec with the paper's default layer sizes (`[64, 64]` tanh trunks, orthogonal init,
    /// mixer 2 × 128) and a transition model.
    pub fn new(n_options: usize, obs_space: Space, action_space: Space) -> Self {
        Self {
            n_options,
            obs_space,
            action_space,
            pi_hidden: vec![64, 64],
            vf_hidden: vec![64, 64],
            transition_hidden: vec![64, 64],
            activation: Activation::Tanh,
            ortho_init: true,
            action_head_gain: ACTION_HEAD_GAIN,
            transition_width: 128,
            transition_depth: 2,
            with_transition: true,
            switch_bias: DEFAULT_SWITCH_BIAS,
            option_critic: None,
            lstm_hidden_size: 0,
            critic_lstm: true,
            features: Features::Flatten,
        }
    }

    /// Rejects specs that cannot be built, so the layer code can index freely.
    pub fn validate(&self) -> Result<(), ModelError> {
        let bad = |msg: String| Err(ModelError::InvalidSpec(msg));
        if self.n_options == 0 {
            return bad("n_options must be at least 1".into());
        }
        for (what, widths) in [
            ("pi_hidden", &self.pi_hidden),
            ("vf_hidden", &self.vf_hidden),
            ("transition_hidden", &self.transition_hidden),
        ] {
            // An empty trunk is the identity (SB3's `net_arch=[]`, CnnPolicy's default).
            if widths.contains(&0) {
                return bad(format!("{what} widths must be positive, got {widths:?}"));
            }
        }
        if self.lstm_hidden_size > 0 && (self.n_options != 1 || self.with_transition) {
            return bad("a recurrent (LSTM) policy has one option and no transition model".into());
        }
        if self.with_transition && (self.transition_width == 0 || self.transition_depth == 0) {
            return bad("transition_width and transition_depth must be positive".into());
        }
        if !self.switch_bias.is_finite() {
            return bad(format!("switch_bias must be finite, got {}", self.switch_bias));
        }
        if !(self.action_head_gain.is_finite() && self.action_head_gain > 0.0) {
            return bad(format!(
                "action_head_gain must be positive, got {}",
                self.action_head_gain
            ));
        }
        for (what, space) in [("obs_space", &self.obs_space), ("action_space", &self.action_space)] {
            match space {
                Space::Discrete(0) => return bad(format!("{what} is Discrete(0)")),
                Space::Box { low, high } if low.is_empty() || low.len() != high.len() => {
                    return bad(format!(
                        "{what} Box has {} low and {} high bounds",
                        low.len(),
                        high.len()
                    ))
                }
                _ => {}
            }
        }
        if let Features::NatureCnn { shape } = self.features {
            let pixels = shape.iter().product::<usize>();
            match &self.obs_space {
                Space::Box { low, .. } if low.len() == pixels => {}
                other => {
                    return bad(format!(
                        "NatureCNN features need a Box observation of {shape:?} = {pixels} values, got {other:?}"
                    ))
                }
            }
            super::nature_cnn::geometry(shape).map_err(ModelError::InvalidSpec)?;
        }
        Ok(())
    }

    /// Width of the policy and value trunks' input: the LSTM output H when the network is
    /// recurrent (SB3's `mlp_extractor` over `lstm_output_dim`), the features otherwise.
    pub fn trunk_input_dim(&self) -> usize {
        if self.lstm_hidden_size > 0 {
            self.lstm_hidden_size
        } else {
            self.feature_dim()
        }
    }

    /// f32s of recurrent state per env: h and c of the actor and the critic LSTM (4H; 2H when
    /// the critic has no LSTM), 0 for a feed-forward network.
    pub fn state_dim(&self) -> usize {
        if self.critic_lstm {
            4 * self.lstm_hidden_size
        } else {
            2 * self.lstm_hidden_size
        }
    }

    /// f32s of per-env acting state a chunk carries in `state0`: the LSTM states for
    /// `ppo-lstm` ([`PolicySpec::state_dim`]), PPOC's and DAC's one-hot previous option z_{−1}
    /// (n; [`OptionCritic::draws_before_acting`]), else 0.
    pub fn chunk_state_dim(&self) -> usize {
        match (self.lstm_hidden_size, self.option_critic) {
            (0, Some(kind)) if kind.draws_before_acting() => self.n_options,
            _ => self.state_dim(),
        }
    }

    /// Width of the features extractor's output, the trunks' input: the one-hot width for
    /// discrete observations, the raw width for boxes, 512 after a NatureCNN.
    pub fn feature_dim(&self) -> usize {
        match self.features {
            Features::Flatten => self.obs_space.feature_dim(),
            Features::NatureCnn { .. } => super::nature_cnn::NATURE_CNN_DIM,
        }
    }

    /// f32s per raw observation (1 for a discrete index).
    pub fn raw_obs_dim(&self) -> usize {
        self.obs_space.raw_dim()
    }

    /// f32s per raw action (1 for a discrete index).
    pub fn raw_action_dim(&self) -> usize {
        self.action_space.raw_dim()
    }

    /// Whether actions are discrete or continuous, with their size.
    pub fn action_kind(&self) -> ActionKind {
        match &self.action_space {
            Space::Discrete(k) => ActionKind::Discrete(*k),
            Space::Box { low, .. } => ActionKind::Continuous(low.len()),
        }
    }

    /// Per-option width of the action head: `|A|` logits or `dim` means.
    pub fn action_params(&self) -> usize {
        match self.action_kind() {
            ActionKind::Discrete(k) | ActionKind::Continuous(k) => k,
        }
    }

    /// Width of the transition model's action embedding (one-hot `|A|` or the raw vector).
    pub fn action_embed_dim(&self) -> usize {
        self.action_params()
    }

    /// Width of the policy trunk's last layer, the input of the action head (the trunk's input
    /// when the trunk is empty).
    pub fn pi_out(&self) -> usize {
        self.pi_hidden.last().copied().unwrap_or(self.trunk_input_dim())
    }

    /// Width of the value trunk's last layer, the input of the value head.
    pub fn vf_out(&self) -> usize {
        self.vf_hidden.last().copied().unwrap_or(self.trunk_input_dim())
    }

    /// Width of the transition trunk's last layer, the state part of the mixer input (the
    /// features when the trunk is empty).
    pub fn transition_out(&self) -> usize {
        self.transition_hidden.last().copied().unwrap_or(self.feature_dim())
    }

    /// Width of the mixer output `m = [x, h_L]` with `x = [transition_out, a_embed]`.
    pub fn mixer_out(&self) -> usize {
        self.transition_out() + self.action_embed_dim() + self.transition_width
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corridor_sizes() {
        let spec = PolicySpec::new(4, Space::Discrete(5), Space::Discrete(2));
        spec.validate().unwrap();
        assert_eq!(spec.feature_dim(), 5);
        assert_eq!(spec.raw_obs_dim(), 1);
        assert_eq!(spec.action_kind(), ActionKind::Discrete(2));
        assert_eq!(spec.mixer_out(), 64 + 2 + 128);
    }

    #[test]
    fn invalid_specs_are_rejected() {
        let mut spec = PolicySpec::new(0, Space::Discrete(5), Space::Discrete(2));
        assert!(matches!(spec.validate(), Err(ModelError::InvalidSpec(_))));
        spec.n_options = 2;
        spec.vf_hidden = vec![64, 0];
        assert!(spec.validate().is_err());
        spec.vf_hidden = vec![64];
        spec.transition_hidden = vec![0];
        let err = spec.validate().unwrap_err().to_string();
        assert!(err.contains("transition_hidden"), "{err}");
        spec.transition_hidden = vec![];
        spec.validate().unwrap();
        assert_eq!(
            spec.transition_out(),
            spec.feature_dim(),
            "an empty trunk is the identity"
        );
        spec.transition_hidden = vec![8];
        spec.validate().unwrap();
        spec.action_space = Space::Box {
            low: vec![0.0],
            high: vec![],
        };
        assert!(spec.validate().is_err());
        spec.action_space = Space::Discrete(0);
        assert!(spec.validate().is_err());
    }

    #[test]
    fn serde_round_trip_and_legacy_hidden_is_named() {
        let mut spec = PolicySpec::new(2, Space::Discrete(3), Space::Discrete(2));
        spec.pi_hidden = vec![256, 256];
        spec.transition_hidden = vec![32];
        spec.activation = Activation::Relu;
        spec.ortho_init = false;
        let json = serde_json::to_string(&spec).unwrap();
        assert!(json.contains("\"activation\":\"relu\""), "{json}");
        assert_eq!(serde_json::from_str::<PolicySpec>(&json).unwrap(), spec);
        let legacy = json.replace("\"pi_hidden\"", "\"hidden\"");
        let err = serde_json::from_str::<PolicySpec>(&legacy).unwrap_err().to_string();
        assert!(err.contains("hidden"), "{err}");
    }
}
