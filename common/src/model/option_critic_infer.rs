//! The plain-f32 mirror of [`super::option_critic::OptionCriticHeads`] for actors: π_Ω(·|s) as
//! probabilities and β(s[, z]) per sample, read by checkpoint key like the rest of
//! [`super::InferenceNet`] (docs/comparison-algorithms.md, "The option-critic network").

use candle_core::Tensor;

use super::dense::{Dense, Trunk};
use super::layout::OptionCriticLayout;
use super::spec::ModelError;

/// π_Ω and β as plain layers.
#[derive(Clone, Debug)]
pub(crate) struct OptionCriticMirror {
    trunk: Trunk,
    policy: Dense,
    beta: Dense,
}

impl OptionCriticMirror {
    /// Reads the layers of `layout` (`option.*`).
    pub(crate) fn load(get: &dyn Fn(&str) -> Option<Tensor>, layout: &OptionCriticLayout) -> Result<Self, ModelError> {
        Ok(Self {
            trunk: Trunk::load(get, &layout.trunk)?,
            policy: Dense::load(get, &layout.policy)?,
            beta: Dense::load(get, &layout.beta)?,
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
