//! The option-critic heads of PPOC and DAC (docs/comparison-algorithms.md, "The option-critic network"): an option
//! policy
//! `π_Ω(z|s) = softmax(Linear(h))` and a termination `β = σ(Linear(h))` on their own trunk
//! `h = trunk(s)` (the `transition` widths, as the authors build theirs from `net_arch.pi`).
//!
//! PPOC (the authors' final code) and DAC have one termination per option, β(s, z)
//! (`Linear(h → n)`); this project's PPOC variant has one β(s) shared by every option
//! (`Linear(h → 1)`). Together they give the option-transition matrix the algorithms act with
//! and the learner re-evaluates:
//!
//! ```text
//! H[z, z'] = (1 − b_z)·1[z' = z] + b_z·π_Ω(z'|s),  b_z = β(s[, z]), or 1 where an episode starts
//! ```
//!
//! PPOC and DAC: row z_{t−1} of H (at s_t) is the distribution of the option z_t acted with at
//! s_t (DAC's high policy π_H(z_t | s_t, z_{t−1}), Zhang & Whiteson 2019). The soap-rl PPOC
//! variant: row z_t of H (at s_t) is p(z_{t+1} | s_t, z_t), the next option decided after acting.
//! Init: trunk gain √2, both heads gain 1.0 (the authors' gains).
//! Parameters: `option.trunk.{k}.*`, `option.policy.*`, `option.beta.*`.

use candle_core::{Module, Tensor, D};
use candle_nn::{Linear, VarBuilder};
use serde::{Deserialize, Serialize};

use super::init::{ParamFactory, UNIT_GAIN};
use super::mlp::Mlp;
use super::spec::PolicySpec;
use super::transition::transition_trunk;

/// Prefix of the option-critic heads.
pub const OPTION: &str = "option";
/// Sub-prefix of the option-policy layer π_Ω.
pub const OPTION_POLICY: &str = "policy";
/// Sub-prefix of the termination layer β.
pub const BETA: &str = "beta";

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

/// π_Ω and β in candle.
#[derive(Clone, Debug)]
pub struct OptionCriticHeads {
    trunk: Mlp,
    policy: Linear,
    beta: Linear,
}

impl OptionCriticHeads {
    /// Builds the layers under `vb` (conventionally the [`OPTION`] prefix).
    pub fn new(
        spec: &PolicySpec,
        kind: OptionCritic,
        factory: &ParamFactory,
        vb: &VarBuilder,
    ) -> candle_core::Result<Self> {
        let n = spec.n_options;
        let trunk = transition_trunk(spec, factory, vb)?;
        let out = spec.transition_out();
        let policy = factory.linear(&vb.pp(OPTION_POLICY), out, n, UNIT_GAIN)?;
        let beta = factory.linear(&vb.pp(BETA), out, kind.width(n), UNIT_GAIN)?;
        Ok(Self { trunk, policy, beta })
    }

    /// `(log π_Ω(·|s)` (B, n), `β(s[, ·])` (B, 1) or (B, n)) for features (B × feature_dim).
    pub fn forward(&self, feats: &Tensor) -> candle_core::Result<(Tensor, Tensor)> {
        let h = self.trunk.forward(feats)?;
        let log_omega = candle_nn::ops::log_softmax(&self.policy.forward(&h)?, D::Minus1)?;
        let beta = candle_nn::ops::sigmoid(&self.beta.forward(&h)?)?;
        Ok((log_omega, beta))
    }
}

/// Fills `out` (n × n) with `H[z, z'] = (1 − b_z)·1[z' = z] + b_z·ω(z')` where `b_z = 1` when
/// `start`, else `beta[z]` (per option, `beta.len() == n`) or `beta[0]` (one shared β). `omega` is
/// π_Ω(·|s) as probabilities. Rows sum to 1 whenever ω does.
pub fn option_transition(omega: &[f32], beta: &[f32], start: bool, out: &mut [f32]) {
    let n = omega.len();
    for (z, row) in out.chunks_exact_mut(n).enumerate() {
        let b = if start {
            1.0
        } else if beta.len() == 1 {
            beta[0]
        } else {
            beta[z]
        };
        for (zp, (h, &w)) in row.iter_mut().zip(omega).enumerate() {
            let stay = if zp == z { 1.0 - b } else { 0.0 };
            *h = stay + b * w;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows are distributions; an episode start makes every row π_Ω; β = 0 is the identity.
    #[test]
    fn transition_rows() {
        let omega = [0.2f32, 0.3, 0.5];
        let mut h = [0.0f32; 9];
        option_transition(&omega, &[0.25, 0.0, 1.0], false, &mut h);
        assert!((h[0] - (0.75 + 0.25 * 0.2)).abs() < 1e-7 && (h[1] - 0.25 * 0.3).abs() < 1e-7);
        assert_eq!(&h[3..6], &[0.0, 1.0, 0.0]);
        assert_eq!(&h[6..9], &omega);
        for row in h.chunks(3) {
            assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        }
        option_transition(&omega, &[0.1], true, &mut h);
        assert!(h.chunks(3).all(|row| row == omega));
        option_transition(&omega, &[0.0], false, &mut h);
        assert_eq!(h, [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    }
}
