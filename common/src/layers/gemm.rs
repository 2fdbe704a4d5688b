//! A bounds-checked matrix product `C = A·B` (or `C += A·B`) over strided f32 views, on the
//! `gemm` crate's kernels (the ones candle's CPU matmul uses, AVX-512/AVX2/FMA picked at run
//! time), single-threaded: the fast path threads over the minibatch instead (ARCHITECTURE.md, "The fast learner").
//!
//! Views carry a row and a column stride, so the transposes of back-propagation
//! (`dW = dZᵀ·X`, `dX = dZ·W`) are free: nothing is copied.

/// A read-only `rows × cols` matrix: element `(i, j)` is `data[i·rs + j·cs]`.
#[derive(Clone, Copy, Debug)]
pub struct View<'a> {
    data: &'a [f32],
    rows: usize,
    cols: usize,
    rs: usize,
    cs: usize,
}

impl<'a> View<'a> {
    /// A row-major matrix whose rows are `rs ≥ cols` values apart (a column band of a wider buffer).
    pub fn strided(data: &'a [f32], rows: usize, cols: usize, rs: usize) -> Self {
        let v = Self {
            data,
            rows,
            cols,
            rs,
            cs: 1,
        };
        v.check();
        v
    }

    /// A contiguous row-major matrix.
    pub fn new(data: &'a [f32], rows: usize, cols: usize) -> Self {
        Self::strided(data, rows, cols, cols)
    }

    /// The transpose, as a view of the same data.
    pub fn t(self) -> Self {
        Self {
            data: self.data,
            rows: self.cols,
            cols: self.rows,
            rs: self.cs,
            cs: self.rs,
        }
    }

    fn check(&self) {
        if self.rows > 0 && self.cols > 0 {
            // Checked: a product that wraps in release would pass as a small index.
            let last = (self.rows - 1)
                .checked_mul(self.rs)
                .and_then(|r| (self.cols - 1).checked_mul(self.cs).and_then(|c| r.checked_add(c)));
            assert!(
                last.is_some_and(|l| l < self.data.len()),
                "matrix view exceeds its buffer"
            );
        }
        assert!(
            isize::try_from(self.rs.max(self.cs)).is_ok(),
            "matrix view exceeds its buffer (stride beyond isize)"
        );
    }
}

/// A writable row-major `rows × cols` matrix with row stride `rs ≥ cols`.
#[derive(Debug)]
pub struct ViewMut<'a> {
    data: &'a mut [f32],
    rows: usize,
    cols: usize,
    rs: usize,
}

impl<'a> ViewMut<'a> {
    /// A row-major matrix whose rows are `rs` values apart.
    pub fn strided(data: &'a mut [f32], rows: usize, cols: usize, rs: usize) -> Self {
        assert!(cols <= rs || rows <= 1, "row stride shorter than a row");
        if rows > 0 && cols > 0 {
            // Checked: a product that wraps in release would pass as a small length.
            let end = (rows - 1).checked_mul(rs).and_then(|r| r.checked_add(cols));
            assert!(end.is_some_and(|e| e <= data.len()), "matrix view exceeds its buffer");
        }
        assert!(
            isize::try_from(rs).is_ok(),
            "matrix view exceeds its buffer (stride beyond isize)"
        );
        Self { data, rows, cols, rs }
    }

    /// A contiguous row-major matrix.
    pub fn new(data: &'a mut [f32], rows: usize, cols: usize) -> Self {
        Self::strided(data, rows, cols, cols)
    }
}

/// `c = a·b`, or `c += a·b` when `accumulate`.
pub fn matmul(c: ViewMut<'_>, a: View<'_>, b: View<'_>, accumulate: bool) {
    matmul_scaled(c, a, b, accumulate, 1.0);
}

/// `c = scale·a·b`, or `c += scale·a·b` when `accumulate` (the scale is the kernel's own
/// factor on the product, so it costs nothing).
pub fn matmul_scaled(c: ViewMut<'_>, a: View<'_>, b: View<'_>, accumulate: bool, scale: f32) {
    assert_eq!((a.rows, b.cols), (c.rows, c.cols), "matmul output shape");
    assert_eq!(a.cols, b.rows, "matmul inner dimension");
    let (m, n, k) = (c.rows, c.cols, a.cols);
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            for i in 0..m {
                c.data[i * c.rs..i * c.rs + n].fill(0.0);
            }
        }
        return;
    }
    // SAFETY: every view was checked to lie inside its slice with checked arithmetic and to
    // have strides that fit in isize (constructors; a transpose swaps checked strides), the
    // shapes agree (asserted above), and `c` is borrowed mutably so it cannot alias `a` or `b`.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.data.as_mut_ptr(),
            1,
            c.rs as isize,
            accumulate,
            a.data.as_ptr(),
            a.cs as isize,
            a.rs as isize,
            b.data.as_ptr(),
            b.cs as isize,
            b.rs as isize,
            1.0,
            scale,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(a: &[f32], b: &[f32], m: usize, k: usize, n: usize) -> Vec<f64> {
        (0..m * n)
            .map(|ij| {
                let (i, j) = (ij / n, ij % n);
                (0..k).map(|l| f64::from(a[i * k + l]) * f64::from(b[l * n + j])).sum()
            })
            .collect()
    }

    #[test]
    fn products_and_transposes_match_a_loop() {
        let (m, k, n) = (7, 5, 3);
        let a: Vec<f32> = (0..m * k).map(|i| ((i * 13 % 7) as f32 - 3.0) / 4.0).collect();
        let b: Vec<f32> = (0..k * n).map(|i| ((i * 5 % 11) as f32 - 5.0) / 3.0).collect();
        let want = naive(&a, &b, m, k, n);
        let mut c = vec![1.0f32; m * n];
        matmul(
            ViewMut::new(&mut c, m, n),
            View::new(&a, m, k),
            View::new(&b, k, n),
            false,
        );
        for (g, w) in c.iter().zip(&want) {
            assert!((f64::from(*g) - w).abs() < 1e-5);
        }
        // Accumulating, with bᵀ stored as n × k and read through a transposed view.
        let bt: Vec<f32> = (0..n * k).map(|jl| b[(jl % k) * n + jl / k]).collect();
        matmul(
            ViewMut::new(&mut c, m, n),
            View::new(&a, m, k),
            View::new(&bt, n, k).t(),
            true,
        );
        for (g, w) in c.iter().zip(&want) {
            assert!((f64::from(*g) - 2.0 * w).abs() < 1e-5);
        }
        // A column band of a wider output buffer, other columns untouched.
        let mut wide = vec![9.0f32; m * (n + 2)];
        matmul(
            ViewMut::strided(&mut wide[2..], m, n, n + 2),
            View::new(&a, m, k),
            View::new(&b, k, n),
            false,
        );
        for i in 0..m {
            assert_eq!(&wide[i * (n + 2)..i * (n + 2) + 2], &[9.0, 9.0]);
            for j in 0..n {
                assert!((f64::from(wide[i * (n + 2) + 2 + j]) - want[i * n + j]).abs() < 1e-5);
            }
        }
    }

    #[test]
    #[should_panic(expected = "exceeds")]
    fn out_of_bounds_views_are_refused() {
        let data = [0.0f32; 5];
        let _ = View::new(&data, 2, 3);
    }

    /// A view whose extent overflows usize: (rows − 1)·rs wraps to 0 in release (2·2⁶³), which
    /// an unchecked bound would take for an index inside the buffer.
    #[test]
    #[should_panic(expected = "exceeds")]
    fn a_view_whose_size_overflows_is_refused() {
        let data = [0.0f32; 4];
        let _ = View::strided(&data, 3, 1, 1usize << 63);
    }

    #[test]
    #[should_panic(expected = "exceeds")]
    fn a_writable_view_whose_size_overflows_is_refused() {
        let mut data = [0.0f32; 4];
        let _ = ViewMut::strided(&mut data, 3, 1, 1usize << 63);
    }

    /// One row needs no stride, but one beyond isize would still reach the kernel as negative.
    #[test]
    #[should_panic(expected = "isize")]
    fn a_stride_beyond_isize_is_refused() {
        let data = [0.0f32; 4];
        let _ = View::strided(&data, 1, 2, usize::MAX);
    }
}
