//! The option policy network as data (ARCHITECTURE.md, "The option policy network"): the one
//! place that turns a [`PolicySpec`] into named layers (checkpoint prefix, shape, init gain,
//! activation). Every backend reads it: the candle model ([`super::OptionPolicy`]), the acting
//! mirror ([`super::InferenceNet`]) and the fast trainer (`crate::fast`), so a layer's name and
//! shape are derived once.
//!
//! Checkpoint keys: `policy.trunk.{k}.*`, `policy.head.*`, `log_std`, `value.trunk.{k}.*`,
//! `value.head.*`, and with the transition model `transition.trunk.{k}.*`,
//! `transition.mixer.{k}.*`, `transition.logits.*`, `transition.gate.*`, and for PPOC/DAC
//! `option.trunk.{k}.*`, `option.policy.*`, `option.beta.*`. The image features extractor and
//! the LSTMs of `ppo-lstm` are described by their own modules.

use super::activation::Activation;
use super::init::{TRUNK_GAIN, UNIT_GAIN};
use super::spec::{ActionKind, OptionCritic, PolicySpec};

/// Prefix of the sub-policy network π_θ.
pub const POLICY: &str = "policy";
/// Prefix of the option-value network V_φ.
pub const VALUE: &str = "value";
/// Prefix of the transition network π_ψ.
pub const TRANSITION: &str = "transition";
/// Sub-prefix of the action and value heads.
pub const HEAD: &str = "head";
/// Key of the state-independent log standard deviation (continuous actions only).
pub const LOG_STD: &str = "log_std";
/// Name of the trunk sub-prefix inside a network's prefix (`policy.trunk.0.weight`, ...).
pub const TRUNK: &str = "trunk";
/// Sub-prefix of the feature-mixer layers.
pub const MIXER: &str = "mixer";
/// Sub-prefix of the `n·n` transition-logit layer.
pub const LOGITS: &str = "logits";
/// Sub-prefix of the switch-gate layer.
pub const GATE: &str = "gate";
/// Prefix of PPOC/DAC's option-critic heads.
pub const OPTION: &str = "option";
/// Sub-prefix of the option-policy layer π_Ω.
pub const OPTION_POLICY: &str = "policy";
/// Sub-prefix of the termination layer β.
pub const BETA: &str = "beta";

/// One linear layer `y = W·x + b`: `{name}.weight` (out × inp) and `{name}.bias` (out),
/// initialised orthogonally with `gain` (or PyTorch's default, per the spec).
#[derive(Clone, Debug, PartialEq)]
pub struct LinearLayer {
    /// Checkpoint prefix, e.g. `policy.trunk.0`.
    pub name: String,
    /// Input width.
    pub inp: usize,
    /// Output width.
    pub out: usize,
    /// Orthogonal-init gain.
    pub gain: f64,
}

impl LinearLayer {
    /// The layer `name` of `inp → out`, initialised with `gain`.
    pub fn new(name: String, inp: usize, out: usize, gain: f64) -> Self {
        LinearLayer { name, inp, out, gain }
    }

    /// Checkpoint key of the weight matrix.
    pub fn weight(&self) -> String {
        format!("{}.weight", self.name)
    }

    /// Checkpoint key of the bias.
    pub fn bias(&self) -> String {
        format!("{}.bias", self.name)
    }
}

/// An MLP trunk `h_k = act(W_k·h_{k−1} + b_k)` (SB3 MlpPolicy's `mlp_extractor`); no layers is
/// the identity (SB3's `net_arch=[]`).
#[derive(Clone, Debug, PartialEq)]
pub struct TrunkLayout {
    /// Input width.
    pub inp: usize,
    /// The layers in order, named `{prefix}.trunk.{k}`.
    pub layers: Vec<LinearLayer>,
    /// The non-linearity after every layer.
    pub activation: Activation,
}

impl TrunkLayout {
    /// `inp → hidden[0] → … → hidden[last]` under `{prefix}.trunk.{k}`, each layer with `gain`.
    pub fn new(prefix: &str, inp: usize, hidden: &[usize], activation: Activation, gain: f64) -> Self {
        let mut width = inp;
        let layers = hidden
            .iter()
            .enumerate()
            .map(|(k, &out)| {
                let layer = LinearLayer::new(format!("{prefix}.{TRUNK}.{k}"), width, out, gain);
                width = out;
                layer
            })
            .collect();
        TrunkLayout {
            inp,
            layers,
            activation,
        }
    }

    /// Output width (the input width when there are no layers).
    pub fn out(&self) -> usize {
        self.layers.last().map_or(self.inp, |l| l.out)
    }
}

/// π_ψ's layers: its trunk over the features, the feature mixer over `x = [trunk(s), embed(a)]`
/// (`h_1 = act(W_1·x)`, `h_k = act(W_k·[x, h_{k−1}])`), and the logit and gate heads over
/// `m = [x, h_L]`.
#[derive(Clone, Debug, PartialEq)]
pub struct TransitionLayout {
    /// The trunk over the features.
    pub trunk: TrunkLayout,
    /// Width of `x = [trunk(s), embed(a)]`.
    pub x_dim: usize,
    /// The mixer layers, named `transition.mixer.{k}`.
    pub mixer: Vec<LinearLayer>,
    /// The mixer's non-linearity (the spec's activation, as in the paper's code).
    pub activation: Activation,
    /// The `n·n` transition logits, `transition.logits`.
    pub logits: LinearLayer,
    /// The switch gate, `transition.gate`.
    pub gate: LinearLayer,
}

/// PPOC/DAC's option-critic heads over their own feature trunk: π_Ω(z|s) and the termination β.
#[derive(Clone, Debug, PartialEq)]
pub struct OptionCriticLayout {
    /// The trunk over the features, `option.trunk.{k}`.
    pub trunk: TrunkLayout,
    /// π_Ω's logits (n), `option.policy`.
    pub policy: LinearLayer,
    /// β's logits (1 or n, per the algorithm), `option.beta`.
    pub beta: LinearLayer,
}

/// The option policy's layers: the sub-policy and value networks, for SOAP and PPOEM the
/// transition model, and for PPOC/DAC the option-critic heads.
#[derive(Clone, Debug, PartialEq)]
pub struct NetLayout {
    /// π_θ's trunk (over the features, or the actor LSTM's output for a recurrent net).
    pub policy: TrunkLayout,
    /// Logits (n·|A|) or Gaussian means (n·dim) of every option, `policy.head`.
    pub action_head: LinearLayer,
    /// Shape (n, dim) of `log_std`, continuous actions only.
    pub log_std: Option<[usize; 2]>,
    /// V_φ's trunk.
    pub value: TrunkLayout,
    /// The option values (n), `value.head`.
    pub value_head: LinearLayer,
    /// π_ψ, when the spec has one.
    pub transition: Option<TransitionLayout>,
    /// π_Ω and β, for PPOC and DAC.
    pub option_critic: Option<OptionCriticLayout>,
}

/// The option policy's layers in one backend's types: trunks `T` and linear layers `L` (candle
/// modules, or the f32 paths' [`crate::layers::Trunk`] and [`crate::layers::Linear`]), as
/// [`NetLayout::build`] makes them.
#[derive(Clone, Debug)]
pub struct NetLayers<T, L> {
    /// π_θ's trunk.
    pub policy: T,
    /// The action head.
    pub action_head: L,
    /// V_φ's trunk.
    pub value: T,
    /// The value head.
    pub value_head: L,
    /// π_ψ's layers, when the spec has them.
    pub transition: Option<TransitionLayers<T, L>>,
}

/// π_ψ's layers in one backend's types.
#[derive(Clone, Debug)]
pub struct TransitionLayers<T, L> {
    /// The trunk over the features.
    pub trunk: T,
    /// The feature mixer.
    pub mixer: Vec<L>,
    /// The `n·n` transition logits.
    pub logits: L,
    /// The switch gate.
    pub gate: L,
}

impl NetLayout {
    /// Every backend's layers of the policy, value and transition networks: `trunk` builds
    /// each trunk and `linear` each other layer, from this one description.
    pub fn build<T, L, E>(
        &self,
        mut trunk: impl FnMut(&TrunkLayout) -> Result<T, E>,
        mut linear: impl FnMut(&LinearLayer) -> Result<L, E>,
    ) -> Result<NetLayers<T, L>, E> {
        let transition = match &self.transition {
            Some(t) => Some(TransitionLayers {
                trunk: trunk(&t.trunk)?,
                mixer: t.mixer.iter().map(&mut linear).collect::<Result<Vec<_>, E>>()?,
                logits: linear(&t.logits)?,
                gate: linear(&t.gate)?,
            }),
            None => None,
        };
        Ok(NetLayers {
            policy: trunk(&self.policy)?,
            action_head: linear(&self.action_head)?,
            value: trunk(&self.value)?,
            value_head: linear(&self.value_head)?,
            transition,
        })
    }

    /// The layers `spec` describes, with SB3's gains: √2 for trunks, `action_head_gain` for the
    /// action head, 1 for the value head and every transition layer after its trunk.
    pub fn of(spec: &PolicySpec) -> Self {
        let n = spec.n_options;
        let act = spec.activation;
        // A recurrent net's trunks read the LSTM outputs instead of the features.
        let trunk_in = spec.trunk_input_dim();
        let policy = TrunkLayout::new(POLICY, trunk_in, &spec.pi_hidden, act, TRUNK_GAIN);
        let action_head = LinearLayer::new(
            format!("{POLICY}.{HEAD}"),
            policy.out(),
            n * spec.action_params(),
            spec.action_head_gain,
        );
        let log_std = match spec.action_kind() {
            ActionKind::Discrete(_) => None,
            ActionKind::Continuous(dim) => Some([n, dim]),
        };
        let value = TrunkLayout::new(VALUE, trunk_in, &spec.vf_hidden, act, TRUNK_GAIN);
        let value_head = LinearLayer::new(format!("{VALUE}.{HEAD}"), value.out(), n, UNIT_GAIN);
        let transition = spec.with_transition.then(|| transition_layout(spec));
        let option_critic = spec.option_critic.map(|kind| option_critic_layout(spec, kind));
        NetLayout {
            policy,
            action_head,
            log_std,
            value,
            value_head,
            transition,
            option_critic,
        }
    }
}

/// The trunk over the features that π_ψ and PPOC/DAC's option heads read, under `prefix`:
/// widths `transition_hidden`, the spec's activation, SB3's trunk gain.
pub fn feature_trunk(spec: &PolicySpec, prefix: &str) -> TrunkLayout {
    TrunkLayout::new(
        prefix,
        spec.feature_dim(),
        &spec.transition_hidden,
        spec.activation,
        TRUNK_GAIN,
    )
}

fn option_critic_layout(spec: &PolicySpec, kind: OptionCritic) -> OptionCriticLayout {
    let (n, out) = (spec.n_options, spec.transition_out());
    OptionCriticLayout {
        trunk: feature_trunk(spec, OPTION),
        policy: LinearLayer::new(format!("{OPTION}.{OPTION_POLICY}"), out, n, UNIT_GAIN),
        beta: LinearLayer::new(format!("{OPTION}.{BETA}"), out, kind.width(n), UNIT_GAIN),
    }
}

fn transition_layout(spec: &PolicySpec) -> TransitionLayout {
    let n = spec.n_options;
    let trunk = feature_trunk(spec, TRANSITION);
    let x_dim = trunk.out() + spec.action_embed_dim();
    let width = spec.transition_width;
    let mixer = (0..spec.transition_depth)
        .map(|k| {
            let inp = if k == 0 { x_dim } else { x_dim + width };
            LinearLayer::new(format!("{TRANSITION}.{MIXER}.{k}"), inp, width, UNIT_GAIN)
        })
        .collect();
    let m_dim = spec.mixer_out();
    TransitionLayout {
        trunk,
        x_dim,
        mixer,
        activation: spec.activation,
        logits: LinearLayer::new(format!("{TRANSITION}.{LOGITS}"), m_dim, n * n, UNIT_GAIN),
        gate: LinearLayer::new(format!("{TRANSITION}.{GATE}"), m_dim, 1, UNIT_GAIN),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use soap_envs::Space;

    /// The names and shapes SB3-style checkpoints carry, for a two-layer SOAP net on a Box(4)
    /// observation with 2 discrete actions and 3 options.
    #[test]
    fn a_soap_net_has_the_checkpoint_layers() {
        let obs = Space::Box {
            low: vec![-1.0; 4],
            high: vec![1.0; 4],
        };
        let spec = PolicySpec::new(3, obs, Space::Discrete(2));
        let layout = NetLayout::of(&spec);
        let names = |t: &TrunkLayout| {
            t.layers
                .iter()
                .map(|l| (l.name.clone(), l.inp, l.out))
                .collect::<Vec<_>>()
        };
        let (h0, h1) = (spec.pi_hidden[0], spec.pi_hidden[1]);
        assert_eq!(
            names(&layout.policy),
            vec![("policy.trunk.0".into(), 4, h0), ("policy.trunk.1".into(), h0, h1)]
        );
        assert_eq!(layout.action_head.weight(), "policy.head.weight");
        assert_eq!((layout.action_head.inp, layout.action_head.out), (h1, 6));
        assert_eq!(layout.log_std, None);
        assert_eq!(layout.value_head.out, 3);
        let tr = layout.transition.expect("SOAP has π_ψ");
        assert_eq!(tr.x_dim, tr.trunk.out() + 2, "one-hot action embedding");
        assert_eq!(tr.mixer[0].name, "transition.mixer.0");
        assert_eq!((tr.logits.inp, tr.logits.out), (spec.mixer_out(), 9));
        assert_eq!((tr.gate.name.as_str(), tr.gate.out), ("transition.gate", 1));
        assert!(TrunkLayout::new(VALUE, 5, &[], spec.activation, TRUNK_GAIN).out() == 5);
    }
}
