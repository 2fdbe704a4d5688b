//! The `[model]` section: the network of the option policy as rl-zoo's `policy_kwargs` configure
//! it (ARCHITECTURE.md, "The option policy network"): `net_arch`, `activation_fn` and `ortho_init`. `ppo.log_std_init`
//! stays with the PPO keys, where earlier configs have it.
//!
//! `net_arch` takes rl-zoo's two forms: a list (`[64, 64]`, the widths of every trunk) or a
//! table `{ pi = [256, 256], vf = [256, 256], transition = [...] }`. A missing `transition`
//! takes `pi`'s widths, as the paper's code builds its transition trunk from `net_arch["pi"]`.
use crate::model::activation::Activation;
use serde::de::{self, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize};
use std::fmt;

/// Network shape and initialisation of the policy π_θ, the values V_φ and the transition π_ψ.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelParams {
    /// Widths of the three trunks.
    pub net_arch: NetArch,
    /// Nonlinearity of the trunks and the transition feature mixer: `"tanh"` or `"relu"`.
    pub activation: Activation,
    /// SB3's orthogonal init with gains (true) or PyTorch's default `nn.Linear` init (false).
    pub ortho_init: bool,
    /// Orthogonal gain of the action head (SB3's `action_net` gain, 0.01, with `ortho_init`).
    /// 0.01 starts every option's sub-policy near uniform and the same as the others; a larger
    /// gain starts the options acting differently (docs/results/soap-seed-search.md, "Why seeds miss"). Unused without
    /// `ortho_init` (PyTorch's default init then applies to the head too).
    pub action_head_gain: f64,
    /// Hidden size of the actor and critic LSTMs of `ppo-lstm` (sb3-contrib's
    /// `lstm_hidden_size`, default 256; the paper's corridor and CartPole settings use 64).
    /// Ignored by the other algorithms.
    pub lstm_hidden_size: usize,
    /// Whether `ppo-lstm`'s critic has an LSTM of its own (sb3-contrib's `enable_critic_lstm`,
    /// default true); false makes the critic a linear layer from the features to H (the paper's
    /// Atari entry). Ignored by the other algorithms.
    pub enable_critic_lstm: bool,
}

impl Default for ModelParams {
    /// SB3's MlpPolicy: `[64, 64]` tanh trunks, orthogonal init.
    fn default() -> Self {
        Self {
            net_arch: NetArch::shared(vec![64, 64]),
            activation: Activation::Tanh,
            ortho_init: true,
            action_head_gain: crate::model::init::ACTION_HEAD_GAIN,
            lstm_hidden_size: DEFAULT_LSTM_HIDDEN,
            enable_critic_lstm: true,
        }
    }
}

/// sb3-contrib's `RecurrentActorCriticPolicy` default `lstm_hidden_size`.
pub const DEFAULT_LSTM_HIDDEN: usize = 256;

/// Hidden-layer widths of each trunk; always written out as the table form.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct NetArch {
    /// Policy trunk (rl-zoo's `pi`).
    pub pi: Vec<usize>,
    /// Value trunk (rl-zoo's `vf`).
    pub vf: Vec<usize>,
    /// Transition trunk.
    pub transition: Vec<usize>,
}

impl NetArch {
    /// The same widths for all three trunks (rl-zoo's list form).
    pub fn shared(widths: Vec<usize>) -> Self {
        Self {
            pi: widths.clone(),
            vf: widths.clone(),
            transition: widths,
        }
    }

    /// The first trunk with a zero width, as `(key, widths)`. An empty list is allowed: that
    /// trunk is the identity (SB3's `net_arch=[]`, CnnPolicy's default, the heads then read the
    /// features directly).
    pub fn invalid(&self) -> Option<(&'static str, &[usize])> {
        [
            ("model.net_arch.pi", &self.pi),
            ("model.net_arch.vf", &self.vf),
            ("model.net_arch.transition", &self.transition),
        ]
        .into_iter()
        .find(|(_, w)| w.contains(&0))
        .map(|(k, w)| (k, w.as_slice()))
    }
}

/// The table form as written: `pi` and `vf` required, `transition` optional.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SplitArch {
    pi: Vec<usize>,
    vf: Vec<usize>,
    transition: Option<Vec<usize>>,
}

impl<'de> Deserialize<'de> for NetArch {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_any(NetArchVisitor)
    }
}

/// Dispatches on the form (list or table), so a mistake gets serde's message for that form
/// (e.g. "unknown field `pj`, expected one of `pi`, `vf`, `transition`").
struct NetArchVisitor;

impl<'de> Visitor<'de> for NetArchVisitor {
    type Value = NetArch;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a list of widths like [64, 64] or a table like { pi = [256, 256], vf = [256, 256] }")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<NetArch, A::Error> {
        let widths = Vec::<usize>::deserialize(de::value::SeqAccessDeserializer::new(seq)).map_err(in_net_arch)?;
        Ok(NetArch::shared(widths))
    }

    fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<NetArch, A::Error> {
        let split = SplitArch::deserialize(de::value::MapAccessDeserializer::new(map)).map_err(in_net_arch)?;
        Ok(NetArch {
            transition: split.transition.unwrap_or_else(|| split.pi.clone()),
            pi: split.pi,
            vf: split.vf,
        })
    }
}

/// Names the key in an error from inside `net_arch` (serde's messages do not say where).
fn in_net_arch<E: de::Error>(e: E) -> E {
    E::custom(format!("model.net_arch: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<ModelParams, String> {
        toml::from_str(s).map_err(|e| e.message().to_string())
    }

    #[test]
    fn both_rl_zoo_forms_parse() {
        let m = parse("net_arch = [32, 16]").unwrap();
        assert_eq!(m.net_arch, NetArch::shared(vec![32, 16]));
        assert_eq!((m.activation, m.ortho_init), (Activation::Tanh, true), "defaults");
        let m = parse("net_arch = { pi = [256, 256], vf = [128] }\nactivation = \"relu\"\northo_init = false").unwrap();
        assert_eq!(
            m.net_arch,
            NetArch {
                pi: vec![256, 256],
                vf: vec![128],
                transition: vec![256, 256]
            },
            "transition follows pi, as in the paper's code"
        );
        assert_eq!((m.activation, m.ortho_init), (Activation::Relu, false));
        let m = parse("[net_arch]\npi = [8]\nvf = [9]\ntransition = [10, 11]").unwrap();
        assert_eq!(m.net_arch.transition, vec![10, 11]);
        // Written out as the table form, which reads back to the same value.
        let text = toml::to_string(&m).unwrap();
        assert_eq!(parse(&text).unwrap(), m, "{text}");
    }

    #[test]
    fn mistakes_are_named() {
        for (input, needle) in [
            ("net_arch = { pj = [1], vf = [1] }", "pj"),
            ("net_arch = { pi = [1] }", "model.net_arch: missing field `vf`"),
            ("net_arch = 64", "list of widths"),
            ("net_arch = [64, -1]", "-1"),
            ("activation = \"gelu\"", "gelu"),
            ("ortho = false", "ortho"),
        ] {
            let err = parse(input).unwrap_err();
            assert!(err.contains(needle), "{input}: {err}");
        }
        let m = parse("net_arch = { pi = [4], vf = [] }").unwrap();
        assert_eq!(m.net_arch.invalid(), None, "an empty trunk is the identity");
        let m = parse("net_arch = { pi = [4], vf = [8, 0] }").unwrap();
        assert_eq!(m.net_arch.invalid(), Some(("model.net_arch.vf", &[8, 0][..])));
        assert_eq!(ModelParams::default().net_arch.invalid(), None);
    }
}
