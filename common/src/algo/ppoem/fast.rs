//! PPOEM's loss on the fast path: value and output gradients of one minibatch slice, equal to
//! [`super::ppoem_loss`] on candle (`common/tests/fast_equals_candle.rs`).

use std::ops::Range;

use crate::fast::loss::{clipped_surrogate, option_terms, prepare, ratio_stats, LossSums};
use crate::fast::{FlatBatch, Workspace};
use crate::loss::LossCoefs;

/// PPOEM (ARCHITECTURE.md, "The PPOEM loss"): `adv` is the normalised Q (B × n × n), `mb.joint` the posterior J.
pub fn loss(ws: &mut Workspace, mb: &FlatBatch, adv: &[f32], rows: Range<usize>, n: usize, c: &LossCoefs) -> LossSums {
    let (k, eps, (lo, hi)) = prepare(ws, mb, rows.len(), n, c);
    let mut sums = LossSums::default();
    for (r, b) in rows.enumerate() {
        let mut mixture = 0.0f64;
        for z in 0..n {
            let (bz, rz) = (b * n + z, r * n + z);
            let pi_old = mb.log_pi_old[bz].exp();
            let mut option_weight = 0.0f32;
            for zp in 0..n {
                let (i, j) = (bz * n + zp, rz * n + zp);
                let p = ws.p[j];
                let old = mb.psi_old[i] * pi_old;
                let joint = mb.joint[i];
                let (s, ds) = clipped_surrogate(p / old, lo, hi, adv[i]);
                sums.surrogate += f64::from(s * joint);
                ws.dp[j] = -k.inv_b * joint * ds / old;
                option_weight += joint;
                mixture += f64::from(mb.zeta[bz]) * f64::from(p);
            }
            let err = mb.returns[bz] - ws.values[rz];
            sums.value += f64::from(err * err * option_weight);
            option_terms(ws, &mut sums, &k, rz, option_weight, err);
        }
        ratio_stats(&mut sums, mixture / f64::from(mb.alpha[b]), None, eps);
    }
    sums
}
