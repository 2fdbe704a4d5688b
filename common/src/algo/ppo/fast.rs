//! PPO's loss on the fast path: value and output gradients of one minibatch slice, equal to
//! [`super::ppo_loss`] on candle (`common/tests/fast_equals_candle.rs`).

use std::ops::Range;

use crate::fast::loss::{clipped_surrogate, prepare, ratio_stats, LossSums};
use crate::fast::{FlatBatch, Workspace};
use crate::loss::LossCoefs;

/// PPO (eq. 2) on a one-option model: `adv` is the normalised A (B); `_n` is 1 (the shape of
/// [`crate::algo::FastLossFn`]).
pub fn loss(ws: &mut Workspace, mb: &FlatBatch, adv: &[f32], rows: Range<usize>, _n: usize, c: &LossCoefs) -> LossSums {
    let (k, eps, (lo, hi)) = prepare(ws, mb, rows.len(), 1, c);
    let mut sums = LossSums::default();
    for (r, b) in rows.enumerate() {
        let log_ratio = ws.log_pi[r] - mb.log_pi_old[b];
        let ratio = log_ratio.exp();
        let (s, ds) = clipped_surrogate(ratio, lo, hi, adv[b]);
        sums.surrogate += f64::from(s);
        ws.dlog_pi[r] = -k.inv_b * ds * ratio;
        let err = mb.returns[b] - ws.values[r];
        sums.value += f64::from(err * err);
        ws.dvalues[r] = k.vf * k.inv_b * -2.0 * err;
        sums.entropy += f64::from(ws.entropy[r]);
        ws.dentropy[r] = k.dent;
        ratio_stats(&mut sums, f64::from(ratio), Some(f64::from(log_ratio)), eps);
    }
    sums
}
