//! Global gradient-norm clipping (torch `clip_grad_norm_`):
//! `‖g‖ = √(Σ_params Σ g²)`; if `‖g‖ > max_norm`, every gradient is scaled by
//! `max_norm / (‖g‖ + 1e−6)`.
//!
//! PPO/SOAP clip at 0.5 (SB3 `max_grad_norm`). The gradient is one flat buffer laid out as
//! [`super::FlatParams`]; only its active ranges (the parameters with a gradient) count. The
//! two learner paths sum the squares in their own fixed order ([`NormSum`]), so each keeps its
//! own bits.

use std::ops::Range;

/// Added to the norm in the scale factor, as torch does, to avoid dividing by zero.
pub const CLIP_EPS: f64 = 1e-6;

/// The order the squares of one range are summed in (float addition is not associative).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NormSum {
    /// One running sum per range, element after element (the candle path's order).
    Sequential,
    /// Eight interleaved partial sums per range, which vectorise (the fast path's order).
    Lanes,
}

/// Clips the `active` ranges of `grads` to a global norm of `max_norm` and returns the norm
/// before clipping. A non-finite norm is returned as is and the gradients are left unscaled
/// (the caller decides whether to skip).
pub fn clip_grad_norm(grads: &mut [f32], active: &[Range<usize>], max_norm: f64, order: NormSum) -> f64 {
    let mut sum_sq = 0.0f64;
    for r in active {
        sum_sq += match order {
            NormSum::Sequential => grads[r.clone()]
                .iter()
                .map(|&x| f64::from(x) * f64::from(x))
                .sum::<f64>(),
            NormSum::Lanes => sum_sq_lanes(&grads[r.clone()]),
        };
    }
    let total = sum_sq.sqrt();
    let scale = max_norm / (total + CLIP_EPS);
    if total.is_finite() && scale < 1.0 {
        let s = scale as f32;
        for r in active {
            grads[r.clone()].iter_mut().for_each(|g| *g *= s);
        }
    }
    total
}

/// Σ x² in f64 over eight interleaved partial sums (a fixed order, so deterministic, and one
/// the compiler can vectorise, unlike a single running sum).
fn sum_sq_lanes(x: &[f32]) -> f64 {
    let mut acc = [0.0f64; 8];
    let chunks = x.chunks_exact(8);
    let tail: f64 = chunks.remainder().iter().map(|&v| f64::from(v) * f64::from(v)).sum();
    for c in chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a += f64::from(v) * f64::from(v);
        }
    }
    acc.iter().sum::<f64>() + tail
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn large_gradients_are_scaled_to_max_norm() {
        // ‖(3, 4, 12)‖ = 13; the inactive entry is neither counted nor scaled.
        for order in [NormSum::Sequential, NormSum::Lanes] {
            let mut grads = [3.0, 4.0, 100.0, 12.0];
            let total = clip_grad_norm(&mut grads, &[0..2, 3..4], 0.5, order);
            assert!((total - 13.0).abs() < 1e-9);
            let scale = 0.5 / (13.0 + 1e-6);
            let want = [3.0 * scale, 4.0 * scale, 100.0, 12.0 * scale];
            for (g, w) in grads.iter().zip(want) {
                assert!((f64::from(*g) - w).abs() < 1e-7, "{g} vs {w}");
            }
        }
    }

    #[test]
    fn small_gradients_are_untouched() {
        let mut grads = [0.1, -0.2, 0.05];
        let total = clip_grad_norm(&mut grads, &[0..2, 2..3], 0.5, NormSum::Sequential);
        assert!((total - (0.01f64 + 0.04 + 0.0025).sqrt()).abs() < 1e-7);
        assert_eq!(grads, [0.1, -0.2, 0.05]);
    }

    /// Both orders give the norm to rounding; over many values they differ in the last bits,
    /// which is why each path keeps its own.
    #[test]
    fn both_orders_agree_to_rounding() {
        let mut grads: Vec<f32> = (0..1001).map(|i| ((i * 37 % 101) as f32 - 50.0) * 1e-3).collect();
        let mut other = grads.clone();
        let a = clip_grad_norm(&mut grads, std::slice::from_ref(&(0..1001)), 1e9, NormSum::Sequential);
        let b = clip_grad_norm(&mut other, std::slice::from_ref(&(0..1001)), 1e9, NormSum::Lanes);
        assert!((a - b).abs() <= 1e-12 * a, "{a} vs {b}");
    }

    #[test]
    fn a_non_finite_norm_leaves_the_gradient_alone() {
        let mut grads = [f32::INFINITY, 1.0];
        let total = clip_grad_norm(&mut grads, std::slice::from_ref(&(0..2)), 0.5, NormSum::Lanes);
        assert!(total.is_infinite());
        assert_eq!(grads[1], 1.0);
    }
}
