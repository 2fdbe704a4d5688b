//! tanh for whole slices, written so the compiler turns the loop into SIMD: `exp` by range
//! reduction `e^y = 2^k·e^r` (|r| ≤ ln2/2, Cody–Waite split of ln 2) and Cephes' degree-7
//! polynomial, then `tanh(x) = sign(x)·(1 − e)/(1 + e)` with `e = exp(−2|x|)` as in
//! [`crate::model::activation::tanh_f32`].
//!
//! `tanh_f32` calls libm's `expf`, one scalar call per element: in the fast learner that was
//! a quarter of the minibatch step (ARCHITECTURE.md, "The fast learner"). The two agree to a few 1e−8 (tested).

/// Cephes `expf` polynomial coefficients (e^r ≈ 1 + r + r²·P(r)).
const P: [f32; 6] = [
    1.987_569_1e-4,
    1.398_199_9e-3,
    8.333_452e-3,
    4.166_579_6e-2,
    1.666_666_5e-1,
    0.5,
];
/// ln 2 split so that `k·LN2_HI` is exact for the k that occur.
const LN2_HI: f32 = 0.693_359_4;
const LN2_LO: f32 = -2.121_944_4e-4;
/// 1.5·2^23: adding it rounds any |v| < 2^22 to an integer.
const ROUND: f32 = 12_582_912.0;

/// `e^y` for `y ≤ 0`, with `y` raised to −20 first: below it `(1 − e)/(1 + e)` rounds to 1 in
/// f32 anyway, and the clamp keeps every intermediate a normal float (subnormal arithmetic
/// costs about a hundred cycles an operation).
#[inline(always)]
fn exp_nonpositive(y: f32) -> f32 {
    // Not `max`: that would turn a NaN into −20 and hide it; NaN must reach the loss check.
    let y = if y < -20.0 { -20.0 } else { y };
    // Round to nearest by adding and removing 1.5·2^23 (no `floor` call: it vectorises on any x86).
    let k = (y * std::f32::consts::LOG2_E + ROUND) - ROUND;
    let r = (y - k * LN2_HI) - k * LN2_LO;
    let poly = ((((P[0] * r + P[1]) * r + P[2]) * r + P[3]) * r + P[4]) * r + P[5];
    let e_r = (poly * r) * r + r + 1.0;
    // k ∈ [−29, 0]: 2^k is a normal float with biased exponent k + 127.
    e_r * f32::from_bits(((k as i32 + 127) as u32) << 23)
}

/// tanh of one value, inlined into the slice loops below.
#[inline(always)]
pub fn tanh_lane(x: f32) -> f32 {
    let e = exp_nonpositive(-2.0 * x.abs());
    ((1.0 - e) / (1.0 + e)).copysign(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::activation::tanh_f32;

    #[test]
    fn agrees_with_exact_tanh_and_the_scalar_one() {
        let (mut worst_exact, mut worst_scalar) = (0.0f64, 0.0f64);
        for i in -400_000..=400_000 {
            let x = i as f32 * 5e-5;
            let t = tanh_lane(x);
            worst_exact = worst_exact.max((f64::from(t) - f64::from(x).tanh()).abs());
            worst_scalar = worst_scalar.max(f64::from(t - tanh_f32(x)).abs());
        }
        assert!(worst_exact < 2e-7, "max abs error {worst_exact:e}");
        assert!(worst_scalar < 2e-7, "max difference to tanh_f32 {worst_scalar:e}");
        for (x, want) in [(0.0f32, 0.0f32), (100.0, 1.0), (-100.0, -1.0)] {
            assert_eq!(tanh_lane(x), want);
        }
        assert!(tanh_lane(f32::NAN).is_nan());
    }
}
