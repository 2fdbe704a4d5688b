//! The plain-f32 mirror of [`super::option_critic::OptionCriticHeads`] for actors: π_Ω(·|s) as
//! probabilities and β(s[, z]) per sample, read by checkpoint key like the rest of
//! [`super::InferenceNet`] (docs/comparison-algorithms.md, "The option-critic network").

use candle_core::Tensor;

use super::dense::{Dense, Trunk};
use super::option_critic::{OptionCritic, BETA, OPTION, OPTION_POLICY};
use super::spec::{ModelError, PolicySpec};

/// π_Ω and β as plain layers.
#[derive(Clone, Debug)]
pub(crate) struct OptionCriticMirror {
    trunk: Trunk,
    policy: Dense,
    beta: Dense,
}

impl OptionCriticMirror {
    /// Reads `option.*` for `spec` with the heads of `kind`.
    pub(crate) fn load(
        get: &dyn Fn(&str) -> Option<Tensor>,
        spec: &PolicySpec,
        kind: OptionCritic,
    ) -> Result<Self, ModelError> {
        let (n, out) = (spec.n_options, spec.transition_out());
        Ok(Self {
            trunk: Trunk::load(
                get,
                OPTION,
                spec.feature_dim(),
                &spec.transition_hidden,
                spec.activation,
            )?,
            policy: Dense::load(get, &format!("{OPTION}.{OPTION_POLICY}"), out, n)?,
            beta: Dense::load(get, &format!("{OPTION}.{BETA}"), out, kind.width(n))?,
        })
    }

    /// π_Ω(·|s) (probabilities, `omega.len() == n`) and σ(β logits) into `beta` for one
    /// sample's features; `tmp` and `hidden` are scratch.
    pub(crate) fn forward(
        &self,
        feat: &[f32],
        tmp: &mut Vec<f32>,
        hidden: &mut Vec<f32>,
        omega: &mut [f32],
        beta: &mut [f32],
    ) {
        self.trunk.forward(feat, tmp, hidden);
        self.policy.forward(hidden, omega);
        let max = omega.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        omega.iter_mut().for_each(|w| *w = (*w - max).exp());
        let sum: f32 = omega.iter().sum();
        omega.iter_mut().for_each(|w| *w /= sum);
        self.beta.forward(hidden, beta);
        beta.iter_mut().for_each(|b| *b = 1.0 / (1.0 + (-*b).exp()));
    }
}
