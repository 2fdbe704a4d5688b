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
use candle_nn::Linear;

use super::init::ParamFactory;
use super::layout::OptionCriticLayout;
use super::mlp::Mlp;

/// π_Ω and β in candle.
#[derive(Clone, Debug)]
pub struct OptionCriticHeads {
    trunk: Mlp,
    policy: Linear,
    beta: Linear,
}

impl OptionCriticHeads {
    /// Builds the layers of `layout`.
    pub fn new(factory: &ParamFactory, layout: &OptionCriticLayout) -> candle_core::Result<Self> {
        Ok(Self {
            trunk: Mlp::new(factory, &layout.trunk)?,
            policy: factory.linear_layer(&layout.policy)?,
            beta: factory.linear_layer(&layout.beta)?,
        })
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
