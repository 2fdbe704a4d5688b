//! The plain-f32 mirror of [`super::option_critic::OptionCriticHeads`] for actors: π_Ω(·|s) as
//! probabilities and β(s[, z]) per sample, read by checkpoint key like the rest of
//! [`super::InferenceNet`] (docs/comparison-algorithms.md, "The option-critic network").

use candle_core::Tensor;

use super::layout::OptionCriticLayout;
use super::spec::ModelError;
use crate::layers::{ActingParams, Linear, Trunk};

/// π_Ω and β as plain layers.
#[derive(Clone, Debug)]
pub(crate) struct OptionCriticMirror {
    trunk: Trunk,
    policy: Linear,
    beta: Linear,
}

impl OptionCriticMirror {
    /// Reads the layers of `layout` (`option.*`) into `params`.
    pub(crate) fn load(
        get: &dyn Fn(&str) -> Option<Tensor>,
        params: &mut ActingParams,
        layout: &OptionCriticLayout,
    ) -> Result<Self, ModelError> {
        Ok(Self {
            trunk: params.trunk(get, &layout.trunk)?,
            policy: params.linear(get, &layout.policy)?,
            beta: params.linear(get, &layout.beta)?,
        })
    }

    /// π_Ω(·|s) (probabilities, `omega.len() == n`) and σ(β logits) into `beta` for one
    /// sample's features, the layers read from `params`; `tmp` and `hidden` are scratch.
    pub(crate) fn forward(
        &self,
        params: &ActingParams,
        feat: &[f32],
        tmp: &mut Vec<f32>,
        hidden: &mut Vec<f32>,
        omega: &mut [f32],
        beta: &mut [f32],
    ) {
        self.trunk.forward_sample(params, feat, tmp, hidden);
        self.policy.forward_sample(params, hidden, omega);
        let max = omega.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        omega.iter_mut().for_each(|w| *w = (*w - max).exp());
        let sum: f32 = omega.iter().sum();
        omega.iter_mut().for_each(|w| *w /= sum);
        self.beta.forward_sample(params, hidden, beta);
        beta.iter_mut().for_each(|b| *b = 1.0 / (1.0 + (-*b).exp()));
    }
}
