//! The minibatch kernel of a [`Linear`] layer, for training: `z = x·Wᵀ + b`, `h = act(z)` for
//! many rows at once as one GEMM, and its backward `dW = dZᵀ·X`, `db = Σ_rows dZ`, `dX = dZ·W`,
//! with `W` (out × in) and `b` read from and their gradients written to the layer's offsets of
//! the flat parameter buffer (ARCHITECTURE.md, "The fast learner").
//!
//! Bias and activation are one pass over the GEMM output, and the activation's derivative is
//! taken from its output (`1 − h²` for tanh, `h > 0` for ReLU), so nothing but `h` is kept.

use super::gemm::{matmul, View, ViewMut};
use super::linear::Linear;
use super::tanh::tanh_lane;
use crate::model::Activation;

/// `h = act(z + b)` in place, row by row (`b` has one entry per column); `act` is the model's
/// activation (tanh vectorised through [`tanh_lane`]), or `None` for the heads.
pub fn bias_act(act: Option<Activation>, z: &mut [f32], bias: &[f32], rs: usize) {
    // Compiled for the best SIMD level the CPU has (AVX2 when present), chosen at run time.
    pulp::Arch::new().dispatch(BiasAct { act, z, bias, rs })
}

/// `dz = dh · act'(z)`, the derivative from the output `h` (rows `hs` apart), in place on the
/// contiguous `dh` (rows of `cols`).
pub fn act_backward(act: Activation, h: &[f32], hs: usize, dh: &mut [f32], cols: usize) {
    for (d_row, h_row) in dh.chunks_exact_mut(cols).zip(h.chunks(hs)) {
        let h_row = &h_row[..cols];
        match act {
            Activation::Tanh => d_row.iter_mut().zip(h_row).for_each(|(d, h)| *d *= 1.0 - h * h),
            Activation::Relu => d_row.iter_mut().zip(h_row).for_each(|(d, h)| {
                if *h <= 0.0 {
                    *d = 0.0
                }
            }),
        }
    }
}

/// The loop of [`bias_act`] as a `pulp` kernel: its body is inlined into a
/// function compiled with the CPU's SIMD features, so the tanh runs 8 lanes at a time.
struct BiasAct<'a> {
    act: Option<Activation>,
    z: &'a mut [f32],
    bias: &'a [f32],
    rs: usize,
}

impl pulp::WithSimd for BiasAct<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Self { act, z, bias, rs } = self;
        let cols = bias.len();
        for row in z.chunks_mut(rs) {
            let row = &mut row[..cols];
            match act {
                Some(Activation::Tanh) => row.iter_mut().zip(bias).for_each(|(v, b)| *v = tanh_lane(*v + b)),
                // A select, not `max`, so a NaN stays a NaN for the non-finite check.
                Some(Activation::Relu) => row.iter_mut().zip(bias).for_each(|(v, b)| {
                    let t = *v + b;
                    *v = if t < 0.0 { 0.0 } else { t };
                }),
                None => row.iter_mut().zip(bias).for_each(|(v, b)| *v += b),
            }
        }
    }
}

/// Rows of a row-major matrix that start `stride` f32s apart: a column band of a wider buffer
/// when the stride exceeds the width a layer reads or writes.
#[derive(Clone, Copy)]
pub struct Band<'a> {
    data: &'a [f32],
    stride: usize,
}

impl<'a> Band<'a> {
    /// Rows of `data`, `stride` apart.
    pub fn new(data: &'a [f32], stride: usize) -> Self {
        Band { data, stride }
    }
}

/// [`Band`] to write into.
pub struct BandMut<'a> {
    data: &'a mut [f32],
    stride: usize,
}

impl<'a> BandMut<'a> {
    /// Rows of `data`, `stride` apart.
    pub fn new(data: &'a mut [f32], stride: usize) -> Self {
        BandMut { data, stride }
    }
}

impl Linear {
    /// `W` (out × in) in the training buffer.
    fn w<'a>(&self, params: &'a [f32]) -> View<'a> {
        View::new(
            &params[self.weight..self.weight + self.out * self.inp],
            self.out,
            self.inp,
        )
    }

    /// `y = act(x·Wᵀ + b)` for `rows` inputs; `x` and `y` may be column bands of wider buffers.
    pub fn forward(&self, params: &[f32], x: Band<'_>, y: BandMut<'_>, rows: usize, act: Option<Activation>) {
        self.forward_by(self.w(params).t(), params, x, y, rows, act);
    }

    /// [`Linear::forward`] with `W` stored transposed (`in × out`): `gemm` multiplies a few rows
    /// by a row-major `Wᵀ` 2–3× faster than by the transpose of a row-major `W`, to the same bits.
    pub fn forward_stored_t(&self, params: &[f32], x: Band<'_>, y: BandMut<'_>, rows: usize, act: Option<Activation>) {
        let w_t = View::new(
            &params[self.weight..self.weight + self.inp * self.out],
            self.inp,
            self.out,
        );
        self.forward_by(w_t, params, x, y, rows, act);
    }

    /// The forward with `w_t` as the view of `Wᵀ`.
    fn forward_by(
        &self,
        w_t: View<'_>,
        params: &[f32],
        x: Band<'_>,
        y: BandMut<'_>,
        rows: usize,
        act: Option<Activation>,
    ) {
        let (Band { data: x, stride: xs }, BandMut { data: y, stride: ys }) = (x, y);
        if rows == 0 {
            return;
        }
        matmul(
            ViewMut::strided(y, rows, self.out, ys),
            View::strided(x, rows, self.inp, xs),
            w_t,
            false,
        );
        bias_act(
            act,
            &mut y[..(rows - 1) * ys + self.out],
            &params[self.bias..self.bias + self.out],
            ys,
        );
    }

    /// Writes `dW = dzᵀ·x` and `db = Σ dz` into `grads` (overwriting: each layer's gradient has
    /// one source) and, if asked, `dx = dz·W` (with `true` beside it, added to `dx` instead).
    pub fn backward(
        &self,
        params: &[f32],
        grads: &mut [f32],
        x: Band<'_>,
        dz: &[f32],
        rows: usize,
        dx: Option<(BandMut<'_>, bool)>,
    ) {
        let Band { data: x, stride: xs } = x;
        let dz_view = View::new(&dz[..rows * self.out], rows, self.out);
        matmul(
            ViewMut::new(
                &mut grads[self.weight..self.weight + self.out * self.inp],
                self.out,
                self.inp,
            ),
            dz_view.t(),
            View::strided(x, rows, self.inp, xs),
            false,
        );
        let db = &mut grads[self.bias..self.bias + self.out];
        db.fill(0.0);
        for row in dz[..rows * self.out].chunks_exact(self.out) {
            db.iter_mut().zip(row).for_each(|(d, g)| *d += g);
        }
        if let Some((BandMut { data: dx, stride: dxs }, accumulate)) = dx {
            matmul(
                ViewMut::strided(dx, rows, self.inp, dxs),
                dz_view,
                self.w(params),
                accumulate,
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Forward and backward of one tanh layer against a loop and a finite difference.
    #[test]
    fn tanh_layer_matches_loops() {
        let (rows, inp, out) = (3, 4, 2);
        let layer = Linear {
            weight: 0,
            bias: inp * out,
            inp,
            out,
        };
        let params: Vec<f32> = (0..inp * out + out).map(|i| ((i * 7 % 5) as f32 - 2.0) / 5.0).collect();
        let x: Vec<f32> = (0..rows * inp).map(|i| ((i * 3 % 7) as f32 - 3.0) / 3.0).collect();
        let mut y = vec![0.0; rows * out];
        layer.forward(
            &params,
            Band::new(&x, inp),
            BandMut::new(&mut y, out),
            rows,
            Some(Activation::Tanh),
        );
        let z = |p: &[f32], r: usize, o: usize| -> f64 {
            f64::from(p[inp * out + o])
                + (0..inp)
                    .map(|i| f64::from(p[o * inp + i]) * f64::from(x[r * inp + i]))
                    .sum::<f64>()
        };
        for r in 0..rows {
            for o in 0..out {
                assert!((f64::from(y[r * out + o]) - z(&params, r, o).tanh()).abs() < 1e-6);
            }
        }
        // L = Σ h: dh = 1, dz = 1 − h².
        let mut dz = vec![1.0f32; rows * out];
        act_backward(Activation::Tanh, &y, out, &mut dz, out);
        let mut grads = vec![0.0f32; params.len()];
        let mut dx = vec![0.0f32; rows * inp];
        let dx_band = BandMut::new(&mut dx, inp);
        layer.backward(
            &params,
            &mut grads,
            Band::new(&x, inp),
            &dz,
            rows,
            Some((dx_band, false)),
        );
        let loss = |p: &[f32]| -> f64 { (0..rows * out).map(|ro| z(p, ro / out, ro % out).tanh()).sum() };
        for (k, g) in grads.iter().enumerate() {
            let mut hi = params.clone();
            hi[k] += 1e-3;
            let mut lo = params.clone();
            lo[k] -= 1e-3;
            let fd = (loss(&hi) - loss(&lo)) / 2e-3;
            assert!((f64::from(*g) - fd).abs() < 1e-3, "param {k}: {g} vs {fd}");
        }
        for r in 0..rows {
            for i in 0..inp {
                let want: f64 = (0..out)
                    .map(|o| f64::from(dz[r * out + o]) * f64::from(params[o * inp + i]))
                    .sum();
                assert!((f64::from(dx[r * inp + i]) - want).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn relu_derivative_is_the_output_mask() {
        let mut z = vec![-1.0f32, 0.5, 2.0, -0.1];
        bias_act(Some(Activation::Relu), &mut z, &[0.5, 0.0], 2);
        assert_eq!(z, vec![0.0, 0.5, 2.5, 0.0]);
        let mut d = vec![1.0f32; 4];
        act_backward(Activation::Relu, &z, 2, &mut d, 2);
        assert_eq!(d, vec![0.0, 1.0, 1.0, 0.0]);
    }
}
