//! An MLP trunk, `h_k = act(W_k·h_{k−1} + b_k)` with `h_0` the features and `act` tanh or ReLU
//! (SB3 MlpPolicy's `mlp_extractor`; ARCHITECTURE.md, "The option policy network").
//!
//! Each of the policy, value and transition networks owns one trunk, with its own widths; its
//! layers and their names come from [`super::layout::TrunkLayout`].

use candle_core::{Module, Tensor};
use candle_nn::Linear;

use super::activation::Activation;
use super::init::ParamFactory;
use super::layout::TrunkLayout;

/// A stack of linear layers, each followed by the activation.
#[derive(Clone, Debug)]
pub struct Mlp {
    layers: Vec<Linear>,
    activation: Activation,
}

impl Mlp {
    /// Builds the layers of `layout`, initialised by `factory` (orthogonal with each layer's
    /// gain and zero biases, or PyTorch's default).
    pub fn new(factory: &ParamFactory, layout: &TrunkLayout) -> candle_core::Result<Self> {
        let layers = layout
            .layers
            .iter()
            .map(|l| factory.linear_layer(l))
            .collect::<candle_core::Result<Vec<_>>>()?;
        Ok(Self {
            layers,
            activation: layout.activation,
        })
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
            let layout = TrunkLayout::new("policy", 3, &[4, 2], activation, 1.0);
            let mlp = Mlp::new(&factory, &layout)?;
            let x = Tensor::new(&[[0.5f64, -1.0, 2.0]], &Device::Cpu)?;
            let got = mlp.forward(&x)?.to_vec2::<f64>()?;
            // Independent evaluation from the stored weights.
            let mut h = vec![0.5f64, -1.0, 2.0];
            for k in 0..2 {
                let data = varmap.data().lock().unwrap();
                let w = data[&format!("policy.trunk.{k}.weight")].as_tensor().to_vec2::<f64>()?;
                let b = data[&format!("policy.trunk.{k}.bias")].as_tensor().to_vec1::<f64>()?;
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
