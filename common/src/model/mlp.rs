//! An MLP trunk, `h_k = act(W_k·h_{k−1} + b_k)` with `h_0` the features and `act` tanh or ReLU
//! (SB3 MlpPolicy's `mlp_extractor`; ARCHITECTURE.md, "The option policy network").
//!
//! Each of the policy, value and transition networks owns one trunk, with its own widths; layer
//! `k` is named `{prefix}.trunk.{k}.weight` / `.bias`.

use candle_core::{Module, Tensor};
use candle_nn::{Linear, VarBuilder};

use super::activation::Activation;
use super::init::ParamFactory;

/// Name of the trunk sub-prefix inside a network's prefix (`policy.trunk.0.weight`, ...).
pub const TRUNK: &str = "trunk";

/// A stack of linear layers, each followed by the activation.
#[derive(Clone, Debug)]
pub struct Mlp {
    layers: Vec<Linear>,
    activation: Activation,
}

impl Mlp {
    /// Builds `in_dim → hidden[0] → … → hidden[last]` under `{vb}.trunk.{k}`, initialised by
    /// `factory` (orthogonal with `gain` and zero biases, or PyTorch's default).
    pub fn new(
        factory: &ParamFactory,
        vb: &VarBuilder,
        in_dim: usize,
        hidden: &[usize],
        gain: f64,
        activation: Activation,
    ) -> candle_core::Result<Self> {
        let vb = vb.pp(TRUNK);
        let mut layers = Vec::with_capacity(hidden.len());
        let mut width = in_dim;
        for (k, &out) in hidden.iter().enumerate() {
            layers.push(factory.linear(&vb.pp(k), width, out, gain)?);
            width = out;
        }
        Ok(Self { layers, activation })
    }

    /// The layers in order, for code that mirrors the forward pass.
    pub fn layers(&self) -> &[Linear] {
        &self.layers
    }
}

impl Module for Mlp {
    fn forward(&self, xs: &Tensor) -> candle_core::Result<Tensor> {
        let mut h = xs.clone();
        for layer in &self.layers {
            h = self.activation.apply(&layer.forward(&h)?)?;
        }
        Ok(h)
    }
}

/// Checkpoint keys of a trunk's layers: `(weight, bias)` names for `k = 0..depth`.
pub fn trunk_param_names(prefix: &str, depth: usize) -> Vec<(String, String)> {
    (0..depth)
        .map(|k| {
            (
                format!("{prefix}.{TRUNK}.{k}.weight"),
                format!("{prefix}.{TRUNK}.{k}.bias"),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    #[test]
    fn trunk_is_activation_of_affine_maps() -> candle_core::Result<()> {
        for (activation, ortho) in [(Activation::Tanh, true), (Activation::Relu, false)] {
            let reference = |v: f64| match activation {
                Activation::Tanh => v.tanh(),
                Activation::Relu => v.max(0.0),
            };
            let varmap = VarMap::new();
            let factory = ParamFactory::new(&varmap, 11, DType::F64, &Device::Cpu).with_ortho_init(ortho);
            let vb = factory.var_builder().pp("policy");
            let mlp = Mlp::new(&factory, &vb, 3, &[4, 2], 1.0, activation)?;
            let x = Tensor::new(&[[0.5f64, -1.0, 2.0]], &Device::Cpu)?;
            let got = mlp.forward(&x)?.to_vec2::<f64>()?;
            // Independent evaluation from the stored weights.
            let mut h = vec![0.5f64, -1.0, 2.0];
            for (w_name, b_name) in trunk_param_names("policy", 2) {
                let data = varmap.data().lock().unwrap();
                let w = data[&w_name].as_tensor().to_vec2::<f64>()?;
                let b = data[&b_name].as_tensor().to_vec1::<f64>()?;
                h = w
                    .iter()
                    .zip(&b)
                    .map(|(row, bi)| reference(row.iter().zip(&h).map(|(a, x)| a * x).sum::<f64>() + bi))
                    .collect();
            }
            for (g, w) in got[0].iter().zip(&h) {
                assert!((g - w).abs() < 1e-12, "{activation}: {g} vs {w}");
            }
        }
        Ok(())
    }
}
