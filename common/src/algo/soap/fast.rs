//! SOAP's loss on the fast path: value and output gradients of one minibatch slice, equal to
//! [`super::soap_loss`] on candle (`common/tests/fast_equals_candle.rs`).

use std::ops::Range;

use crate::fast::loss::{clipped_surrogate, option_terms, prepare, ratio_stats, LossSums};
use crate::fast::{FlatBatch, Workspace};
use crate::loss::LossCoefs;

/// SOAP (eqs. 45–46): `adv` is the normalised GOA G (B × n).
pub fn loss(ws: &mut Workspace, mb: &FlatBatch, adv: &[f32], rows: Range<usize>, n: usize, c: &LossCoefs) -> LossSums {
    let (k, eps, (lo_f, hi_f)) = prepare(ws, mb, rows.len(), n, c);
    let mut sums = LossSums::default();
    for (r, b) in rows.enumerate() {
        let alpha = mb.alpha[b];
        let mut ratio = 0.0f64;
        for z in 0..n {
            let (bz, rz) = (b * n + z, r * n + z);
            let zeta = mb.zeta[bz];
            let w = zeta / alpha;
            let pi_old = mb.log_pi_old[bz].exp();
            for zp in 0..n {
                let (i, j) = (bz * n + zp, rz * n + zp);
                let p = ws.p[j];
                let old = mb.psi_old[i] * pi_old;
                let (s, ds) = clipped_surrogate(p, old * lo_f, old * hi_f, adv[b * n + zp]);
                sums.surrogate += f64::from(w * s);
                ws.dp[j] = -k.inv_b * w * ds;
                ratio += f64::from(zeta) * f64::from(p);
            }
            let err = mb.returns[bz] - ws.values[rz];
            sums.value += f64::from(zeta * err * err);
            option_terms(ws, &mut sums, &k, rz, zeta, err);
        }
        ratio_stats(&mut sums, ratio / f64::from(alpha), None, eps);
    }
    sums
}
