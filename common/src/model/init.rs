//! Seeded parameter initialisation (ARCHITECTURE.md, "The option policy network"), one of two schemes for every linear
//! layer:
//!
//! - SB3's `ortho_init = True` (the default): orthogonal `W = gain · Q` (the semantics of
//!   `torch.nn.init.orthogonal_`) with a per-layer gain and zero biases;
//! - `ortho_init = False` (rl-zoo's tuned MuJoCo entries): SB3 then leaves PyTorch's own
//!   `nn.Linear` initialisation, `kaiming_uniform_(a = √5)` weights, which is
//!   `U(−1/√fan_in, 1/√fan_in)` since the bound is `gain·√(3/fan_in)` with `gain = √(2/(1 + a²)) = 1/√3`,
//!   and biases `U(−1/√fan_in, 1/√fan_in)`. The gains are not used then.
//!
//! # Orthogonal
//!
//! For a weight of shape `(rows, cols)` draw a Gaussian matrix `A`, transposed to be tall when
//! `rows < cols`; take its thin QR factorisation `A = Q·R` with the sign convention
//! `diag(R) > 0` (torch multiplies `Q` by `sign(diag(R))`), transpose back, and scale by `gain`.
//! The result has orthonormal rows (`W·Wᵀ = gain²·I`) when `rows ≤ cols`, orthonormal columns
//! (`Wᵀ·W = gain²·I`) otherwise.
//!
//! Every parameter gets its own ChaCha8 stream derived from `(seed, name)`, so a parameter's
//! initial value does not depend on which other layers exist or on construction order: a PPO
//! net and a one-option SOAP net built from the same seed share their policy and value weights.

use candle_core::{DType, Device, Shape, Tensor, Var};
use candle_nn::{Linear, VarBuilder, VarMap};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Gain of the three MLP trunks (SB3 `ortho_init`: √2 for tanh trunks).
pub const TRUNK_GAIN: f64 = std::f64::consts::SQRT_2;
/// Gain of the action head: near-uniform initial sub-policies (SB3 uses 0.01).
pub const ACTION_HEAD_GAIN: f64 = 0.01;
/// Gain of the value head and of every transition-model layer after its trunk.
pub const UNIT_GAIN: f64 = 1.0;

/// Returns the ChaCha8 stream that initialises the parameter `name`, so that initial values
/// are reproducible per parameter from one run seed.
pub fn param_rng(seed: u64, name: &str) -> ChaCha8Rng {
    // FNV-1a over the name selects the stream; the seed selects the key.
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for byte in name.bytes() {
        hash ^= u64::from(byte);
        hash = hash.wrapping_mul(0x0100_0000_01b3);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(hash);
    rng
}

/// An orthogonal `(rows, cols)` matrix scaled by `gain`, row-major, in f64 so the
/// orthogonality holds to machine precision before any cast.
pub fn orthogonal(rows: usize, cols: usize, gain: f64, rng: &mut ChaCha8Rng) -> Vec<f64> {
    if rows == 0 || cols == 0 {
        return Vec::new();
    }
    // Work on the tall orientation: `tall_rows ≥ tall_cols`, columns to orthonormalise.
    let transpose = rows < cols;
    let (tall_rows, tall_cols) = if transpose { (cols, rows) } else { (rows, cols) };
    // Column-major storage of the tall matrix: column j is q[j*tall_rows..(j+1)*tall_rows].
    let mut q = vec![0.0f64; tall_rows * tall_cols];
    for j in 0..tall_cols {
        loop {
            let col: Vec<f64> = (0..tall_rows).map(|_| rng.sample(StandardNormal)).collect();
            if let Some(unit) = orthonormalise(&q[..j * tall_rows], tall_rows, col) {
                q[j * tall_rows..(j + 1) * tall_rows].copy_from_slice(&unit);
                break;
            }
        }
    }
    let mut out = vec![0.0f64; rows * cols];
    for j in 0..tall_cols {
        for i in 0..tall_rows {
            let value = gain * q[j * tall_rows + i];
            // Tall element (i, j) is W[i, j], or W[j, i] when we transposed.
            if transpose {
                out[j * cols + i] = value;
            } else {
                out[i * cols + j] = value;
            }
        }
    }
    out
}

/// Gram-Schmidt step (applied twice, "twice is enough") of `col` against the orthonormal
/// columns in `basis`; `None` if `col` is numerically inside their span (redraw it).
fn orthonormalise(basis: &[f64], len: usize, mut col: Vec<f64>) -> Option<Vec<f64>> {
    let start_norm = col.iter().map(|x| x * x).sum::<f64>().sqrt();
    for _pass in 0..2 {
        for prev in basis.chunks_exact(len) {
            let dot: f64 = prev.iter().zip(&col).map(|(a, b)| a * b).sum();
            col.iter_mut().zip(prev).for_each(|(c, p)| *c -= dot * p);
        }
    }
    let norm = col.iter().map(|x| x * x).sum::<f64>().sqrt();
    // Positive normalisation gives diag(R) > 0, torch's sign convention.
    if !norm.is_finite() || norm <= 1e-10 * start_norm.max(1e-300) {
        return None;
    }
    col.iter_mut().for_each(|c| *c /= norm);
    Some(col)
}

/// `n` draws of PyTorch's default `nn.Linear` init for a layer of `fan_in` inputs:
/// `U(−1/√fan_in, 1/√fan_in)`, the bound of both its weights and its biases.
pub fn torch_default_uniform(n: usize, fan_in: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let bound = 1.0 / (fan_in.max(1) as f64).sqrt();
    (0..n).map(|_| rng.random_range(-bound..bound)).collect()
}

/// Creates (or overwrites in place) named parameters of a [`VarMap`] with explicit values, so
/// that layers built through a [`VarBuilder`] find them already initialised.
#[derive(Clone)]
pub struct ParamFactory {
    varmap: VarMap,
    seed: u64,
    dtype: DType,
    device: Device,
    ortho_init: bool,
}

impl ParamFactory {
    /// A factory writing into `varmap`; parameters are drawn from per-name streams of `seed`,
    /// orthogonal (see [`ParamFactory::with_ortho_init`]).
    pub fn new(varmap: &VarMap, seed: u64, dtype: DType, device: &Device) -> Self {
        Self {
            varmap: varmap.clone(),
            seed,
            dtype,
            device: device.clone(),
            ortho_init: true,
        }
    }

    /// Orthogonal layers with gains (`true`) or PyTorch's default `nn.Linear` init (`false`).
    pub fn with_ortho_init(mut self, ortho_init: bool) -> Self {
        self.ortho_init = ortho_init;
        self
    }

    /// The builder rooted at this factory's map, for naming layers with `pp(..)` prefixes.
    pub fn var_builder(&self) -> VarBuilder<'static> {
        VarBuilder::from_varmap(&self.varmap, self.dtype, &self.device)
    }

    /// Sets parameter `name` under `vb`'s prefix to `values` (row-major, `shape`) and returns it.
    pub fn set(&self, vb: &VarBuilder, name: &str, shape: &[usize], values: Vec<f64>) -> candle_core::Result<Tensor> {
        let full = full_name(vb, name);
        let value = Tensor::from_vec(values, Shape::from(shape.to_vec()), &self.device)?.to_dtype(self.dtype)?;
        {
            let mut data = self
                .varmap
                .data()
                .lock()
                .map_err(|_| candle_core::Error::Msg("VarMap mutex poisoned".into()))?;
            match data.get(&full) {
                // Keep the existing Var (optimisers may hold references to it).
                Some(var) => var.set(&value)?,
                None => {
                    data.insert(full, Var::from_tensor(&value)?);
                }
            }
        }
        vb.get(shape.to_vec(), name)
    }

    /// The layer `layer` describes, under the root prefix (its name is the full prefix).
    pub fn linear_layer(&self, layer: &super::layout::LinearLayer) -> candle_core::Result<Linear> {
        self.linear(&self.var_builder().pp(&layer.name), layer.inp, layer.out, layer.gain)
    }

    /// A linear layer `in_dim → out_dim` named `{prefix}.weight` / `{prefix}.bias`: an orthogonal
    /// weight of `gain` and a zero bias, or without orthogonal init PyTorch's default (weight and
    /// bias from their own streams, `gain` unused).
    pub fn linear(&self, vb: &VarBuilder, in_dim: usize, out_dim: usize, gain: f64) -> candle_core::Result<Linear> {
        let mut rng = param_rng(self.seed, &full_name(vb, "weight"));
        let (weight, bias) = if self.ortho_init {
            (orthogonal(out_dim, in_dim, gain, &mut rng), vec![0.0; out_dim])
        } else {
            let weight = torch_default_uniform(out_dim * in_dim, in_dim, &mut rng);
            let mut bias_rng = param_rng(self.seed, &full_name(vb, "bias"));
            (weight, torch_default_uniform(out_dim, in_dim, &mut bias_rng))
        };
        let weight = self.set(vb, "weight", &[out_dim, in_dim], weight)?;
        let bias = self.set(vb, "bias", &[out_dim], bias)?;
        Ok(Linear::new(weight, Some(bias)))
    }
}

/// The checkpoint key of parameter `name` under `vb`'s prefix.
fn full_name(vb: &VarBuilder, name: &str) -> String {
    let prefix = vb.prefix();
    if prefix.is_empty() {
        name.to_string()
    } else {
        format!("{prefix}.{name}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `M·Mᵀ` of a row-major `(rows, cols)` matrix.
    fn gram_rows(m: &[f64], rows: usize, cols: usize) -> Vec<f64> {
        let mut g = vec![0.0; rows * rows];
        for i in 0..rows {
            for j in 0..rows {
                g[i * rows + j] = (0..cols).map(|k| m[i * cols + k] * m[j * cols + k]).sum();
            }
        }
        g
    }

    fn transpose(m: &[f64], rows: usize, cols: usize) -> Vec<f64> {
        let mut t = vec![0.0; rows * cols];
        for i in 0..rows {
            for j in 0..cols {
                t[j * rows + i] = m[i * cols + j];
            }
        }
        t
    }

    fn assert_scaled_identity(g: &[f64], size: usize, gain: f64) {
        for i in 0..size {
            for j in 0..size {
                let want = if i == j { gain * gain } else { 0.0 };
                let got = g[i * size + j];
                assert!((got - want).abs() < 1e-10, "gram[{i},{j}] = {got}, want {want}");
            }
        }
    }

    #[test]
    fn wide_matrix_has_orthonormal_rows() {
        let gain = std::f64::consts::SQRT_2;
        let (rows, cols) = (5, 12);
        let w = orthogonal(rows, cols, gain, &mut param_rng(7, "wide"));
        assert_scaled_identity(&gram_rows(&w, rows, cols), rows, gain);
    }

    #[test]
    fn tall_matrix_has_orthonormal_columns() {
        let gain = 0.01;
        let (rows, cols) = (16, 3);
        let w = orthogonal(rows, cols, gain, &mut param_rng(7, "tall"));
        let wt = transpose(&w, rows, cols);
        assert_scaled_identity(&gram_rows(&wt, cols, rows), cols, gain);
    }

    #[test]
    fn square_matrix_is_orthogonal_both_ways() {
        let w = orthogonal(64, 64, 1.0, &mut param_rng(3, "square"));
        assert_scaled_identity(&gram_rows(&w, 64, 64), 64, 1.0);
        assert_scaled_identity(&gram_rows(&transpose(&w, 64, 64), 64, 64), 64, 1.0);
    }

    #[test]
    fn streams_depend_on_seed_and_name_only() {
        let a = orthogonal(4, 4, 1.0, &mut param_rng(1, "policy.trunk.0.weight"));
        let b = orthogonal(4, 4, 1.0, &mut param_rng(1, "policy.trunk.0.weight"));
        let c = orthogonal(4, 4, 1.0, &mut param_rng(1, "value.trunk.0.weight"));
        let d = orthogonal(4, 4, 1.0, &mut param_rng(2, "policy.trunk.0.weight"));
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }

    #[test]
    fn factory_initialises_named_linear() -> candle_core::Result<()> {
        let varmap = VarMap::new();
        let factory = ParamFactory::new(&varmap, 5, DType::F32, &Device::Cpu);
        let vb = factory.var_builder().pp("value").pp("head");
        let layer = factory.linear(&vb, 6, 3, 1.0)?;
        let names: Vec<String> = varmap.data().lock().unwrap().keys().cloned().collect();
        assert!(names.contains(&"value.head.weight".to_string()), "{names:?}");
        assert!(names.contains(&"value.head.bias".to_string()), "{names:?}");
        let bias = layer.bias().expect("bias").to_vec1::<f32>()?;
        assert_eq!(bias, vec![0.0; 3]);
        let w = layer.weight().to_vec2::<f32>()?;
        let flat: Vec<f64> = w.iter().flatten().map(|&x| f64::from(x)).collect();
        let g = gram_rows(&flat, 3, 6);
        for i in 0..3 {
            for j in 0..3 {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((g[i * 3 + j] - want).abs() < 1e-6);
            }
        }
        Ok(())
    }
}
