//! One convolution of a flat-parameter network, one sample at a time: `Y = act(s·W·Pᵀ + b)`,
//! where `P` is the sample's patch matrix (im2col), `W` the flattened kernel `(out, C·k·k)` in
//! torch's `(c, ky, kx)` order, and `s` a scale folded into the product (1/255 for raw frames).
//! The backward pass is `dW = s·dZ·P`, `db = Σ_positions dZ`, `dP = dZᵀ·W` and col2im.
//!
//! Activations are channel-major per sample (`C × H × W`, torch's layout), so the output of a
//! convolution is the next one's input and the last one's is torch's flatten order. The forward
//! reads the patches as `Pᵀ` built row-major ([`Conv::columns`]), the backward's `dW` reads `P`
//! row-major ([`Conv::im2col`]): the layout `gemm` multiplies fastest in each product, with the
//! same bits as any other layout of the same matrix.

use super::gemm::{matmul_scaled, View, ViewMut};
use crate::model::nature_cnn::{ConvGeometry, ConvLayer};

/// A convolution's geometry and the offsets of its kernel and bias in a flat buffer.
#[derive(Clone, Debug)]
pub struct Conv {
    /// Sizes of the convolution.
    pub geometry: ConvGeometry,
    /// Offset of the flattened kernel `(out, C·k·k)`.
    pub weight: usize,
    /// Offset of the bias (out).
    pub bias: usize,
}

impl Conv {
    /// `layer` with its kernel at `weight` and its bias at `bias`.
    pub fn at(layer: &ConvLayer, weight: usize, bias: usize) -> Self {
        Conv {
            geometry: layer.geometry,
            weight,
            bias,
        }
    }

    /// Output positions `H'·W'`.
    pub fn positions(&self) -> usize {
        let (h, w) = self.geometry.out_hw();
        h * w
    }

    /// Values of one sample's input.
    pub fn in_len(&self) -> usize {
        self.geometry.input.iter().product()
    }

    /// Values of one sample's output.
    pub fn out_len(&self) -> usize {
        self.geometry.out_channels * self.positions()
    }

    /// Multiply-adds of one sample's forward.
    pub fn macs(&self) -> usize {
        self.out_len() * self.geometry.patch_len()
    }

    fn w<'a>(&self, params: &'a [f32]) -> View<'a> {
        let (out, pl) = (self.geometry.out_channels, self.geometry.patch_len());
        View::new(&params[self.weight..self.weight + out * pl], out, pl)
    }

    /// The patch matrix of one sample `x` (`C·H·W`) into `p` (positions × `C·k·k`).
    pub fn im2col(&self, x: &[f32], p: &mut Vec<f32>) {
        let g = &self.geometry;
        p.resize(self.positions() * g.patch_len(), 0.0);
        // NatureCNN's kernel sizes get loops and copies of known length (moves, not a memcpy
        // call).
        match g.kernel {
            8 => gather(g, 8, x, p, copy_k::<8>),
            4 => gather(g, 4, x, p, copy_k::<4>),
            3 => gather(g, 3, x, p, copy_k::<3>),
            k => gather(g, k, x, p, <[f32]>::copy_from_slice),
        }
    }

    /// The transposed patch matrix `Pᵀ` of one sample `x` into `cols` (`C·k·k` × positions): row
    /// `(c, ky, kx)` holds `x[c, oy·s + ky, ox·s + kx]` over the positions. The input's rows are
    /// first split by column phase (column mod `s`) into `phases`, so that each row of `cols` is
    /// runs of `W'` contiguous values. `gemm` multiplies a row-major `Pᵀ` 1.1–1.4× faster than
    /// the transpose of a row-major `P` at NatureCNN's shapes.
    pub fn columns(&self, x: &[f32], phases: &mut Vec<f32>, cols: &mut Vec<f32>) {
        let g = &self.geometry;
        let ([c_in, h, w], (h_out, w_out), s, k) = (g.input, g.out_hw(), g.stride, g.kernel);
        let width = w.div_ceil(s);
        phases.resize(c_in * h * s * width, 0.0);
        for (row, split) in x.chunks_exact(w).zip(phases.chunks_exact_mut(s * width)) {
            for (px, phase) in split.chunks_exact_mut(width).enumerate() {
                // A phase's last value lies past the row when s does not divide W; no patch reads it.
                phase
                    .iter_mut()
                    .zip(row[px..].iter().step_by(s))
                    .for_each(|(d, v)| *d = *v);
            }
        }
        cols.resize(g.patch_len() * h_out * w_out, 0.0);
        let mut runs = cols.chunks_exact_mut(w_out);
        for c in 0..c_in {
            for ky in 0..k {
                for kx in 0..k {
                    for oy in 0..h_out {
                        let src = ((c * h + oy * s + ky) * s + kx % s) * width + kx / s;
                        runs.next()
                            .expect("one run per row and output row")
                            .copy_from_slice(&phases[src..src + w_out]);
                    }
                }
            }
        }
    }

    /// Adds the patch gradients `dp` (positions × `C·k·k`) back onto their inputs in `dx`.
    fn col2im(&self, dp: &[f32], dx: &mut [f32]) {
        let g = &self.geometry;
        match g.kernel {
            8 => scatter(g, 8, dp, dx, add_k::<8>),
            4 => scatter(g, 4, dp, dx, add_k::<4>),
            3 => scatter(g, 3, dp, dx, add_k::<3>),
            k => scatter(g, k, dp, dx, add_any),
        }
    }

    /// `y = ReLU(scale·W·Pᵀ + b)` of one sample `x` (`y`: out × positions), with `phases` and
    /// `cols` as the scratch of [`Conv::columns`].
    pub fn forward(
        &self,
        params: &[f32],
        x: &[f32],
        scale: f32,
        (phases, cols): (&mut Vec<f32>, &mut Vec<f32>),
        y: &mut [f32],
    ) {
        self.columns(x, phases, cols);
        let (out, pl, pos) = (self.geometry.out_channels, self.geometry.patch_len(), self.positions());
        matmul_scaled(
            ViewMut::new(&mut y[..out * pos], out, pos),
            self.w(params),
            View::new(cols, pl, pos),
            false,
            scale,
        );
        let bias = &params[self.bias..self.bias + out];
        for (row, b) in y.chunks_exact_mut(pos).zip(bias) {
            // A select, not `max`, so a NaN stays a NaN for the non-finite check.
            row.iter_mut().for_each(|v| {
                let t = *v + b;
                *v = if t < 0.0 { 0.0 } else { t };
            });
        }
    }

    /// One sample's backward from `dy` = dL/dy (consumed: masked by the ReLU into dL/dz), with
    /// `y` its output and `x` its input: adds `scale·dZ·P` and `Σ dZ` into the kernel's and the
    /// bias's gradients (overwriting them when `first`), and, if asked, adds dL/dx into `dx`.
    #[allow(clippy::too_many_arguments)]
    pub fn backward(
        &self,
        params: &[f32],
        grads: &mut [f32],
        (x, y, scale): (&[f32], &[f32], f32),
        dy: &mut [f32],
        first: bool,
        (p, dp): (&mut Vec<f32>, &mut Vec<f32>),
        dx: Option<&mut [f32]>,
    ) {
        let (out, pl, pos) = (self.geometry.out_channels, self.geometry.patch_len(), self.positions());
        dy.iter_mut().zip(y).for_each(|(d, h)| {
            if *h <= 0.0 {
                *d = 0.0
            }
        });
        self.im2col(x, p);
        let dz = View::new(&dy[..out * pos], out, pos);
        matmul_scaled(
            ViewMut::new(&mut grads[self.weight..self.weight + out * pl], out, pl),
            dz,
            View::new(p, pos, pl),
            !first,
            scale,
        );
        let db = &mut grads[self.bias..self.bias + out];
        for (d, row) in db.iter_mut().zip(dy.chunks_exact(pos)) {
            let s: f32 = row.iter().sum();
            *d = if first { s } else { *d + s };
        }
        if let Some(dx) = dx {
            dp.resize(pos * pl, 0.0);
            matmul_scaled(ViewMut::new(dp, pos, pl), dz.t(), self.w(params), false, scale);
            self.col2im(dp, dx);
        }
    }
}

/// Calls `visit` with the input offset of each `k`-value run of a patch matrix, in the
/// matrix's order (positions row by row; in a row, channels, then kernel rows). Nested loops
/// rather than a division per run, and `k` passed as a literal where it is known, so the loops
/// have fixed bounds.
#[inline(always)]
fn runs(g: &ConvGeometry, k: usize, mut visit: impl FnMut(usize)) {
    let ([c_in, h, w], (h_out, w_out), s) = (g.input, g.out_hw(), g.stride);
    for oy in 0..h_out {
        for ox in 0..w_out {
            for c in 0..c_in {
                let corner = (c * h + oy * s) * w + ox * s;
                for ky in 0..k {
                    visit(corner + ky * w);
                }
            }
        }
    }
}

/// The patch rows of [`Conv::im2col`]: each run of the input copied by `copy`, which for
/// NatureCNN's kernel sizes has a length known at compile time.
#[inline(always)]
fn gather(g: &ConvGeometry, k: usize, x: &[f32], p: &mut [f32], copy: impl Fn(&mut [f32], &[f32])) {
    let mut rows = p.chunks_exact_mut(k);
    runs(g, k, |src| {
        copy(rows.next().expect("one run per patch row"), &x[src..src + k])
    });
}

/// The runs of [`Conv::col2im`]: each patch run added onto its input run by `add`.
#[inline(always)]
fn scatter(g: &ConvGeometry, k: usize, dp: &[f32], dx: &mut [f32], add: impl Fn(&mut [f32], &[f32])) {
    let mut rows = dp.chunks_exact(k);
    runs(g, k, |dst| {
        add(&mut dx[dst..dst + k], rows.next().expect("one run per patch row"))
    });
}

/// Copies `K` values.
#[inline(always)]
fn copy_k<const K: usize>(dst: &mut [f32], src: &[f32]) {
    let dst: &mut [f32; K] = dst.try_into().expect("K values");
    *dst = src.try_into().expect("K values");
}

/// Adds `K` values of `src` onto `dst`.
#[inline(always)]
fn add_k<const K: usize>(dst: &mut [f32], src: &[f32]) {
    let dst: &mut [f32; K] = dst.try_into().expect("K values");
    let src: &[f32; K] = src.try_into().expect("K values");
    dst.iter_mut().zip(src).for_each(|(d, g)| *d += g);
}

/// Adds `src` onto `dst`, any length.
fn add_any(dst: &mut [f32], src: &[f32]) {
    dst.iter_mut().zip(src).for_each(|(d, g)| *d += g);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Forward against a direct convolution and the gradients against central differences of
    /// `L = Σ c·y` in f64, on a 2×9×8 input with a scale: a 3×3 kernel of stride 2 (a size
    /// with its own copy), a 5×5 one of stride 1 (the general copy) and a 4×4 one of stride 3
    /// (a stride that does not divide the width).
    #[test]
    fn one_convolution_matches_loops_and_finite_differences() {
        for (kernel, stride) in [(3, 2), (5, 1), (4, 3)] {
            check_against_loops(kernel, stride);
        }
    }

    fn check_against_loops(k: usize, stride: usize) {
        let geometry = ConvGeometry {
            input: [2, 9, 8],
            out_channels: 3,
            kernel: k,
            stride,
        };
        let layer = ConvLayer {
            name: "c".into(),
            geometry,
            gain: 1.0,
        };
        let pl = geometry.patch_len();
        let conv = Conv::at(&layer, 0, 3 * pl);
        let params: Vec<f32> = (0..3 * pl + 3).map(|i| ((i * 7 % 11) as f32 - 4.0) / 9.0).collect();
        let x: Vec<f32> = (0..conv.in_len()).map(|i| ((i * 5 % 13) as f32 - 5.0) / 4.0).collect();
        let c: Vec<f64> = (0..conv.out_len()).map(|i| ((i * 3 % 7) as f64 - 3.0) / 2.0).collect();
        let scale = 0.5f32;
        let direct = |p: &[f32], x: &[f32]| -> Vec<f64> {
            let (h_out, w_out) = geometry.out_hw();
            let [c_in, h, w] = geometry.input;
            let mut y = vec![0.0; conv.out_len()];
            for o in 0..3 {
                for oy in 0..h_out {
                    for ox in 0..w_out {
                        let mut acc = 0.0f64;
                        for ci in 0..c_in {
                            for ky in 0..k {
                                for kx in 0..k {
                                    let wv = f64::from(p[((o * c_in + ci) * k + ky) * k + kx]);
                                    acc += wv * f64::from(x[(ci * h + oy * stride + ky) * w + ox * stride + kx]);
                                }
                            }
                        }
                        y[(o * h_out + oy) * w_out + ox] = (f64::from(scale) * acc + f64::from(p[3 * pl + o])).max(0.0);
                    }
                }
            }
            y
        };
        let (mut p, mut dp, mut phases) = (Vec::new(), Vec::new(), Vec::new());
        let mut y = vec![0.0f32; conv.out_len()];
        conv.forward(&params, &x, scale, (&mut phases, &mut p), &mut y);
        let want = direct(&params, &x);
        for (g, w) in y.iter().zip(&want) {
            assert!((f64::from(*g) - w).abs() < 1e-5, "{g} vs {w}");
        }
        let mut dy: Vec<f32> = c.iter().map(|v| *v as f32).collect();
        let mut grads = vec![9.0f32; params.len()];
        let mut dx = vec![0.0f32; x.len()];
        conv.backward(
            &params,
            &mut grads,
            (&x, &y, scale),
            &mut dy,
            true,
            (&mut p, &mut dp),
            Some(&mut dx),
        );
        let loss = |p: &[f32], x: &[f32]| -> f64 { direct(p, x).iter().zip(&c).map(|(y, c)| y * c).sum() };
        let fd = |f: &dyn Fn(f32) -> f64| (f(1e-2) - f(-1e-2)) / 2e-2;
        for (k, g) in grads.iter().enumerate() {
            let num = fd(&|d| {
                let mut q = params.clone();
                q[k] += d;
                loss(&q, &x)
            });
            assert!((f64::from(*g) - num).abs() < 1e-3, "param {k}: {g} vs {num}");
        }
        for (i, g) in dx.iter().enumerate() {
            let num = fd(&|d| {
                let mut q = x.clone();
                q[i] += d;
                loss(&params, &q)
            });
            assert!((f64::from(*g) - num).abs() < 1e-3, "input {i}: {g} vs {num}");
        }
    }
}
