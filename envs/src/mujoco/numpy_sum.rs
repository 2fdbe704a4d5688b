//! `np.sum` bit for bit: numpy reduces a contiguous float array by pairwise summation,
//!
//! ```text
//! sum(a, n) = Σ_i a_i sequentially                          n < 8
//!           = tree(r_0..r_7) + Σ_{i ≥ 8⌊n/8⌋} a_i           n ≤ 128, r_j = Σ_k a_{8k+j}
//!           = sum(a, m) + sum(a + m, n − m)                 otherwise, m = ⌊n/2⌋ − (⌊n/2⌋ mod 8)
//! tree(r) = ((r_0 + r_1) + (r_2 + r_3)) + ((r_4 + r_5) + (r_6 + r_7))
//! ```
//! starting from the identity 0, in the array's own dtype (float32 sums stay float32).
//! gymnasium's reward terms (`np.sum(np.square(action))`, contact costs) go through it, and
//! a plain left-to-right sum differs in the last bit for 8 or more terms (Ant, Humanoid).

/// The float operations the pairwise sum needs; implemented for f32 and f64.
pub trait SumFloat: Copy + std::ops::Add<Output = Self> + std::ops::Mul<Output = Self> {
    /// The additive identity numpy starts its reduction from.
    const ZERO: Self;
}

impl SumFloat for f32 {
    const ZERO: Self = 0.0;
}

impl SumFloat for f64 {
    const ZERO: Self = 0.0;
}

/// numpy's block size below which the 8-accumulator loop runs without splitting.
const PAIRWISE_BLOCK: usize = 128;

/// `np.sum(values)` with numpy's pairwise order.
pub fn numpy_sum<T: SumFloat>(values: &[T]) -> T {
    let n = values.len();
    if n < 8 {
        return values.iter().fold(T::ZERO, |acc, &v| acc + v);
    }
    if n <= PAIRWISE_BLOCK {
        let mut r = [T::ZERO; 8];
        r.copy_from_slice(&values[..8]);
        let whole = n - n % 8;
        for block in values[8..whole].chunks_exact(8) {
            for (acc, &v) in r.iter_mut().zip(block) {
                *acc = *acc + v;
            }
        }
        let tree = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        return values[whole..].iter().fold(tree, |acc, &v| acc + v);
    }
    let half = n / 2;
    let split = half - half % 8;
    numpy_sum(&values[..split]) + numpy_sum(&values[split..])
}

/// `np.sum(np.square(values))`: squares in the array's dtype, then the pairwise sum.
pub fn numpy_sum_of_squares<T: SumFloat>(values: &[T]) -> T {
    // Fixed-size stack buffer for the common case keeps stepping allocation-free.
    let mut small = [T::ZERO; PAIRWISE_BLOCK];
    if values.len() <= PAIRWISE_BLOCK {
        for (s, &v) in small.iter_mut().zip(values) {
            *s = v * v;
        }
        return numpy_sum(&small[..values.len()]);
    }
    let squares: Vec<T> = values.iter().map(|&v| v * v).collect();
    numpy_sum(&squares)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_sums_are_sequential() {
        let v = [0.1f32, 0.2, 0.3, 1e8, -1e8, 0.4];
        let seq = v.iter().fold(0.0f32, |a, &b| a + b);
        assert_eq!(numpy_sum(&v).to_bits(), seq.to_bits());
    }

    #[test]
    fn eight_accumulators_then_tree_then_tail() {
        // 10 values: r_j = a_j for j < 8, tree over them, then a_8, a_9 added in order.
        let v: Vec<f64> = (0..10).map(|i| 1.0 / (i as f64 + 3.0)).collect();
        let r = &v[..8];
        let tree = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        let expected = (tree + v[8]) + v[9];
        assert_eq!(numpy_sum(&v).to_bits(), expected.to_bits());
        // 16 values: second block folds into the accumulators before the tree.
        let w: Vec<f64> = (0..16).map(|i| (i as f64 * 0.37).sin()).collect();
        let r: Vec<f64> = (0..8).map(|j| w[j] + w[j + 8]).collect();
        let tree = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        assert_eq!(numpy_sum(&w).to_bits(), tree.to_bits());
    }

    #[test]
    fn long_sums_split_at_a_multiple_of_eight() {
        let v: Vec<f64> = (0..300).map(|i| (i as f64 * 0.11).cos()).collect();
        // 300 → 144 + 156; 144 → 72 + 72; 156 → 72 + 84.
        let expected =
            (numpy_sum(&v[..72]) + numpy_sum(&v[72..144])) + (numpy_sum(&v[144..216]) + numpy_sum(&v[216..]));
        assert_eq!(numpy_sum(&v).to_bits(), expected.to_bits());
        let squares: Vec<f64> = v.iter().map(|x| x * x).collect();
        assert_eq!(numpy_sum_of_squares(&v).to_bits(), numpy_sum(&squares).to_bits());
    }
}
