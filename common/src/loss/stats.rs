//! [`LossStats`]: the loss scalars CleanRL and SB3 log, one declaration for a minibatch's values
//! (`f32`, as the loss computes them) and an update's means over its minibatches (`f64`).

use serde::{Deserialize, Serialize};

/// The logged scalars of the PPO-family losses: of one minibatch (`LossStats<f32>`) or averaged
/// over an update's minibatches (`LossStats<f64>`, the default), so every record of them
/// (progress.csv, TensorBoard, `Status`) names the same figures.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LossStats<F = f64> {
    /// `L_pi`, the clipped surrogate's loss (`losses/policy_loss`).
    pub policy_loss: F,
    /// `L_v`, the value loss (`losses/value_loss`).
    pub value_loss: F,
    /// Mean entropy of π_θ(·|s,z) over samples and options (`losses/entropy`).
    pub entropy: F,
    /// `mean((r − 1) − log r)`, CleanRL's KL estimator (`losses/approx_kl`).
    pub approx_kl: F,
    /// `mean(|r − 1| > ε)`, the fraction of clipped ratios (`losses/clipfrac`).
    pub clipfrac: F,
}

impl LossStats<f64> {
    /// Adds a minibatch's scalars to these sums, each widened to `f64` before the addition.
    pub fn add(&mut self, minibatch: &LossStats<f32>) {
        self.policy_loss += minibatch.policy_loss as f64;
        self.value_loss += minibatch.value_loss as f64;
        self.entropy += minibatch.entropy as f64;
        self.approx_kl += minibatch.approx_kl as f64;
        self.clipfrac += minibatch.clipfrac as f64;
    }

    /// These sums divided by the number of minibatches `count`: the update's means.
    pub fn mean(&self, count: f64) -> Self {
        Self {
            policy_loss: self.policy_loss / count,
            value_loss: self.value_loss / count,
            entropy: self.entropy / count,
            approx_kl: self.approx_kl / count,
            clipfrac: self.clipfrac / count,
        }
    }
}
