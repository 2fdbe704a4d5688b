//! What the fast-path losses share (ARCHITECTURE.md, "Losses"): each algorithm's fast loss (in its
//! folder of [`crate::algo`], `fast.rs`) takes one slice of a minibatch and gives its value
//! and its gradient with respect to the network outputs (joint p, log π, entropies, values),
//! which [`super::net::NetPlan::backward`] takes from there.
//!
//! Each loss is a mean over the whole minibatch, so a slice's terms are summed here and divided
//! by the minibatch size B; slices only add up. `min`/`max` split the gradient at ties half and
//! half, as candle's backward does (inside the clip band `p·G` and `clip(p)·G` are the same
//! number, so this is the common case, and it sums to the full gradient there).

use super::batch::FlatBatch;
use super::net::Workspace;
use crate::loss::normalize::NORM_EPS;
use crate::loss::LossCoefs;

/// Sums over a slice, in f64; [`LossSums::add`] combines slices in a fixed order.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LossSums {
    /// Σ of the per-sample surrogate (L_pi = −Σ/B).
    pub surrogate: f64,
    /// Σ of the per-sample value loss (L_v = Σ/B).
    pub value: f64,
    /// Σ of the per-sample, per-option entropies.
    pub entropy: f64,
    /// Σ of `(r − 1) − log r` over samples.
    pub kl: f64,
    /// Samples with `|r − 1| > ε`.
    pub clipped: f64,
}

impl LossSums {
    /// Adds another slice's sums.
    pub fn add(&mut self, o: &LossSums) {
        self.surrogate += o.surrogate;
        self.value += o.value;
        self.entropy += o.entropy;
        self.kl += o.kl;
        self.clipped += o.clipped;
    }
}

/// `(d out/d a, d out/d b)` for `out = min(a, b)` or `max(a, b)`: 1 to the argument equal to
/// the result, half each on a tie (candle's rule).
#[inline]
fn split(out: f32, a: f32, b: f32) -> (f32, f32) {
    let (ma, mb) = (f32::from(u8::from(out == a)), f32::from(u8::from(out == b)));
    (ma / (mb + 1.0), mb / (ma + 1.0))
}

/// `clamp(x, lo, hi) = min(max(x, lo), hi)` and its derivative in x.
#[inline]
fn clamp_grad(x: f32, lo: f32, hi: f32) -> (f32, f32) {
    let c1 = x.max(lo);
    let c = c1.min(hi);
    (c, split(c1, x, lo).0 * split(c, c1, hi).0)
}

/// `min(u·k, clip·k)` for the unclipped `x` (u = x) and its derivative in x.
#[inline]
pub(crate) fn clipped_surrogate(x: f32, lo: f32, hi: f32, k: f32) -> (f32, f32) {
    let (c, dc) = clamp_grad(x, lo, hi);
    let (u, v) = (x * k, c * k);
    let s = u.min(v);
    let (du, dv) = split(s, u, v);
    (s, du * k + dv * k * dc)
}

/// SB3's advantage normalisation (as [`crate::loss::normalize_adv`]: f64 moments, an f32 affine map).
pub fn normalize_into(adv: &[f32], norm: bool, out: &mut Vec<f32>) {
    out.clear();
    out.extend_from_slice(adv);
    let count = adv.len();
    if !norm || count < 2 {
        return;
    }
    let mean = adv.iter().map(|&x| f64::from(x)).sum::<f64>() / count as f64;
    let var = adv.iter().map(|&x| (f64::from(x) - mean).powi(2)).sum::<f64>() / (count - 1) as f64;
    let scale = 1.0 / (var.sqrt() + NORM_EPS);
    let (mul, add) = (scale as f32, (-mean * scale) as f32);
    out.iter_mut().for_each(|x| *x = *x * mul + add);
}

/// The shared tail: entropy bonus and diagnostics bookkeeping per sample.
pub(crate) struct Scale {
    /// 1/B.
    pub(crate) inv_b: f32,
    /// The entropy bonus's gradient per output, −ent_coef/(B·n).
    pub(crate) dent: f32,
    /// vf_coef.
    pub(crate) vf: f32,
}

impl Scale {
    fn new(mb: &FlatBatch, n: usize, c: &LossCoefs) -> Self {
        Self {
            inv_b: 1.0 / mb.len as f32,
            dent: -(c.ent_coef as f32) * (1.0 / (mb.len * n) as f32),
            vf: c.vf_coef as f32,
        }
    }
}

/// Sizes the output-gradient buffers for `rows` samples; the scales, ε and the clip factors
/// `(1 − ε, 1 + ε)` in f32.
pub(crate) fn prepare(
    ws: &mut Workspace,
    mb: &FlatBatch,
    rows: usize,
    n: usize,
    c: &LossCoefs,
) -> (Scale, f64, (f32, f32)) {
    ws.dp.resize(rows * n * n, 0.0);
    for buf in [&mut ws.dlog_pi, &mut ws.dentropy, &mut ws.dvalues] {
        buf.resize(rows * n, 0.0);
    }
    let eps = c.clip_coef;
    (Scale::new(mb, n, c), eps, ((1.0 - eps) as f32, (1.0 + eps) as f32))
}

/// Option z's value-loss gradient (its weight `w`, its prediction error `err`) and entropy terms
/// at output row `rz`, for a loss whose gradient reaches log π only through p (SOAP, PPOEM).
#[inline]
pub(crate) fn option_terms(ws: &mut Workspace, sums: &mut LossSums, k: &Scale, rz: usize, w: f32, err: f32) {
    ws.dvalues[rz] = k.vf * k.inv_b * w * -2.0 * err;
    sums.entropy += f64::from(ws.entropy[rz]);
    ws.dentropy[rz] = k.dent;
    ws.dlog_pi[rz] = 0.0;
}

/// approx_kl and clipfrac terms of one sample's ratio (`log_ratio` when known exactly).
pub(crate) fn ratio_stats(sums: &mut LossSums, ratio: f64, log_ratio: Option<f64>, eps: f64) {
    sums.kl += (ratio - 1.0) - log_ratio.unwrap_or_else(|| ratio.ln());
    if (ratio - 1.0).abs() > eps {
        sums.clipped += 1.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ties_split_the_gradient_like_candle() {
        assert_eq!(split(1.0, 1.0, 2.0), (1.0, 0.0));
        assert_eq!(split(2.0, 1.0, 2.0), (0.0, 1.0));
        assert_eq!(split(1.0, 1.0, 1.0), (0.5, 0.5));
        // Inside the band the surrogate's derivative is the full k; above it with k > 0, zero.
        assert_eq!(clipped_surrogate(1.0, 0.8, 1.2, 2.0), (2.0, 2.0));
        assert_eq!(clipped_surrogate(1.5, 0.8, 1.2, 2.0).1, 0.0);
        assert_eq!(clipped_surrogate(1.5, 0.8, 1.2, -2.0).1, -2.0);
    }
}
