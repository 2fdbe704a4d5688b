//! The trunk activation (ARCHITECTURE.md, "The option policy network"): tanh (SB3's MlpPolicy default, the paper's
//! corridor
//! and CartPole nets) or ReLU (rl-zoo's tuned MuJoCo entries, which the paper's code copies).
//!
//! tanh goes through one exponential, `tanh(x) = sign(x)·(1 − e)/(1 + e)` with `e = exp(−2|x|)`,
//! and `d tanh(x)/dx = 1 − tanh²(x)` for back-propagation.
//!
//! libm's `tanhf` (via `expm1f`) was over 20% of a batch-64 SOAP update and about half of a
//! batch-1 inference step; one `expf` is about 4× cheaper. The absolute error stays below 2e−7
//! in f32 (tested below), far under the 1e−5 agreement the inference mirror is held to. f64
//! tensors keep the exact libm tanh so gradient-check tests stay at machine precision. The
//! candle model and the f32 mirror share [`tanh_f32`] and [`Activation::apply_f32`], so both
//! evaluate the same function.

use candle_core::{CpuStorage, CustomOp1, Layout, Shape, Tensor};
use serde::{Deserialize, Serialize};

/// The nonlinearity after every trunk layer and every transition feature-mixer layer (the
/// paper's code hands its `activation_fn` to both; heads stay linear).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// tanh (SB3's default `activation_fn`).
    #[default]
    Tanh,
    /// max(0, x) (rl-zoo's `activation_fn=nn.ReLU`).
    Relu,
}

impl Activation {
    /// The name as written in configs (`"tanh"`, `"relu"`).
    pub fn as_str(self) -> &'static str {
        match self {
            Activation::Tanh => "tanh",
            Activation::Relu => "relu",
        }
    }

    /// Element-wise activation of a candle tensor, with gradient.
    pub fn apply(self, x: &Tensor) -> candle_core::Result<Tensor> {
        match self {
            Activation::Tanh => tanh(x),
            Activation::Relu => x.relu(),
        }
    }

    /// The same function on a plain f32 slice, in place (the inference mirror).
    #[inline]
    pub fn apply_f32(self, xs: &mut [f32]) {
        match self {
            Activation::Tanh => xs.iter_mut().for_each(|v| *v = tanh_f32(*v)),
            Activation::Relu => xs.iter_mut().for_each(|v| *v = v.max(0.0)),
        }
    }
}

impl std::fmt::Display for Activation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Scalar f32 tanh through one `exp` (absolute error < 2e−7).
#[inline]
pub fn tanh_f32(x: f32) -> f32 {
    let e = (-2.0 * x.abs()).exp();
    ((1.0 - e) / (1.0 + e)).copysign(x)
}

/// The candle op behind [`tanh`]: f32 through [`tanh_f32`], f64 exact.
struct FastTanh;

impl CustomOp1 for FastTanh {
    fn name(&self) -> &'static str {
        "fast-tanh"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let Some((start, end)) = layout.contiguous_offsets() else {
            candle_core::bail!("fast-tanh needs a contiguous input");
        };
        let out = match storage {
            CpuStorage::F32(v) => CpuStorage::F32(v[start..end].iter().map(|&x| tanh_f32(x)).collect()),
            CpuStorage::F64(v) => CpuStorage::F64(v[start..end].iter().map(|x| x.tanh()).collect()),
            _ => candle_core::bail!("fast-tanh supports f32 and f64 tensors only"),
        };
        Ok((out, layout.shape().clone()))
    }

    fn bwd(&self, _arg: &Tensor, res: &Tensor, grad_res: &Tensor) -> candle_core::Result<Option<Tensor>> {
        Ok(Some(grad_res.mul(&res.sqr()?.affine(-1.0, 1.0)?)?))
    }
}

/// Element-wise tanh with gradient ([`Activation::Tanh`]).
pub fn tanh(x: &Tensor) -> candle_core::Result<Tensor> {
    if x.is_contiguous() {
        x.apply_op1(FastTanh)
    } else {
        x.contiguous()?.apply_op1(FastTanh)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device, Var};

    #[test]
    fn scalar_is_accurate() {
        let mut worst = 0.0f64;
        for i in -200_000..=200_000 {
            let x = i as f32 * 1e-4;
            worst = worst.max((f64::from(tanh_f32(x)) - f64::from(x).tanh()).abs());
        }
        assert!(worst < 2e-7, "max abs error {worst:e}");
        assert_eq!(tanh_f32(0.0), 0.0);
        assert_eq!(tanh_f32(100.0), 1.0);
        assert_eq!(tanh_f32(-100.0), -1.0);
    }

    #[test]
    fn op_matches_candle_tanh_with_gradient() -> candle_core::Result<()> {
        for dtype in [DType::F32, DType::F64] {
            let x = Var::from_tensor(
                &Tensor::new(&[[-3.0f64, -0.4, 0.0], [0.01, 0.7, 5.0]], &Device::Cpu)?.to_dtype(dtype)?,
            )?;
            let weights = Tensor::new(&[[1.0f64, -2.0, 0.5], [3.0, 1.5, -1.0]], &Device::Cpu)?.to_dtype(dtype)?;
            let ours = tanh(x.as_tensor())?;
            let reference = x.as_tensor().tanh()?;
            let g_ours = ours.mul(&weights)?.sum_all()?.backward()?;
            let g_ref = reference.mul(&weights)?.sum_all()?.backward()?;
            let tol = if dtype == DType::F64 { 1e-15 } else { 1e-6 };
            let pairs = [
                (ours.flatten_all()?, reference.flatten_all()?),
                (
                    g_ours.get(x.as_tensor()).unwrap().flatten_all()?,
                    g_ref.get(x.as_tensor()).unwrap().flatten_all()?,
                ),
            ];
            for (a, b) in pairs {
                let (a, b) = (
                    a.to_dtype(DType::F64)?.to_vec1::<f64>()?,
                    b.to_dtype(DType::F64)?.to_vec1::<f64>()?,
                );
                for (p, q) in a.iter().zip(&b) {
                    assert!((p - q).abs() < tol, "{dtype:?}: {p} vs {q}");
                }
            }
        }
        // Non-contiguous input (a transpose) is accepted.
        let t = Tensor::new(&[[0.1f32, 0.2], [0.3, 0.4]], &Device::Cpu)?.t()?;
        assert_eq!(tanh(&t)?.dims(), &[2, 2]);
        Ok(())
    }

    #[test]
    fn relu_candle_and_f32_agree_with_gradient() -> candle_core::Result<()> {
        let values = [-2.0f32, -0.5, 0.25, 3.0];
        let x = Var::from_tensor(&Tensor::new(&values, &Device::Cpu)?)?;
        let y = Activation::Relu.apply(x.as_tensor())?;
        assert_eq!(y.to_vec1::<f32>()?, vec![0.0, 0.0, 0.25, 3.0]);
        let grad = y.sum_all()?.backward()?;
        assert_eq!(
            grad.get(x.as_tensor()).unwrap().to_vec1::<f32>()?,
            vec![0.0, 0.0, 1.0, 1.0]
        );
        let mut mirror = values;
        Activation::Relu.apply_f32(&mut mirror);
        assert_eq!(mirror.to_vec(), y.to_vec1::<f32>()?);
        let mut t = values;
        Activation::Tanh.apply_f32(&mut t);
        assert_eq!(t.to_vec(), Activation::Tanh.apply(x.as_tensor())?.to_vec1::<f32>()?);
        Ok(())
    }

    #[test]
    fn names_round_trip_through_serde() {
        #[derive(Deserialize, Serialize)]
        struct W {
            a: Activation,
        }
        let w: W = toml::from_str("a = \"relu\"").unwrap();
        assert_eq!(w.a, Activation::Relu);
        assert_eq!(
            toml::to_string(&W { a: Activation::Tanh }).unwrap().trim(),
            "a = \"tanh\""
        );
        let err = toml::from_str::<W>("a = \"gelu\"").err().unwrap().to_string();
        assert!(err.contains("gelu") && err.contains("relu"), "{err}");
    }
}
