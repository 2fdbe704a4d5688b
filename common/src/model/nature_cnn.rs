//! The NatureCNN feature extractor (Mnih et al. 2015), as SB3's `CnnPolicy` puts it in front of
//! the policy, value and transition trunks for image observations (the paper's Atari rows):
//!
//! ```text
//! x = obs / 255                       C×H×W, frames stacked channel-first
//! conv 32 × 8×8 stride 4, ReLU
//! conv 64 × 4×4 stride 2, ReLU
//! conv 64 × 3×3 stride 1, ReLU
//! flatten (channel-major, torch's order), Linear → 512, ReLU
//! ```
//!
//! One extractor is shared by every head (SB3's `share_features_extractor=True`, which the
//! paper's option policies keep), so [`super::OptionPolicy::features`] returns its 512 outputs and
//! everything downstream is unchanged.
//!
//! # Why im2col by hand
//! candle's `conv2d` backward also computes the gradient of the input with a naive
//! `conv_transpose2d`, even for the first layer whose input (the frames) needs none. Each
//! convolution here is instead a gather of patches (`index_select` with a precomputed index)
//! followed by one matrix product, so the forward and backward passes are GEMMs and scatters.
//! Activations are kept batch-last (`C·H·W × B` rows): a gathered row is then B contiguous
//! floats, and the product `W (out × C·k·k) · P (C·k·k × H'·W'·B)` lands directly in the next
//! layer's batch-last layout.
//!
//! Kernels are stored flattened as `(out, C·k·k)` in torch's `(in, kh, kw)` order, so they are
//! torch's `Conv2d.weight.flatten(1)`; the default init (uniform ±1/√fan_in) and orthogonal
//! init of a flattened kernel are the same as a linear layer's with `fan_in = C·k·k`.
use candle_core::{DType, Device, Tensor};
use candle_nn::{Linear, Module, VarBuilder};

use super::init::{ParamFactory, TRUNK_GAIN};
use super::layout::LinearLayer;

/// Prefix of the extractor's parameters (`features.conv.{k}.*`, `features.linear.*`).
pub const FEATURES: &str = "features";
/// Width of the extractor's output (SB3's `features_dim`).
pub const NATURE_CNN_DIM: usize = 512;
/// `(out_channels, kernel, stride)` of the three convolutions.
pub const CONV_LAYERS: [(usize, usize, usize); 3] = [(32, 8, 4), (64, 4, 2), (64, 3, 1)];

/// Sizes of one convolution, derived from its input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvGeometry {
    /// Input channels, height, width.
    pub input: [usize; 3],
    /// Output channels.
    pub out_channels: usize,
    /// Square kernel size and stride.
    pub kernel: usize,
    /// Stride in both directions.
    pub stride: usize,
}

impl ConvGeometry {
    /// Output height and width (no padding): `(H − k) / s + 1`.
    pub fn out_hw(&self) -> (usize, usize) {
        let [_, h, w] = self.input;
        ((h - self.kernel) / self.stride + 1, (w - self.kernel) / self.stride + 1)
    }

    /// Input values per output position (`C·k·k`).
    pub fn patch_len(&self) -> usize {
        self.input[0] * self.kernel * self.kernel
    }
}

/// The three convolutions' geometry for a `[C, H, W]` input, or why it is too small.
pub fn geometry(shape: [usize; 3]) -> Result<[ConvGeometry; 3], String> {
    let mut input = shape;
    let mut out = Vec::with_capacity(3);
    for (k, &(out_channels, kernel, stride)) in CONV_LAYERS.iter().enumerate() {
        if input[0] == 0 || input[1] < kernel || input[2] < kernel {
            return Err(format!(
                "an image of {shape:?} (C, H, W) is too small for NatureCNN: conv {k} ({kernel}×{kernel}) sees {:?}",
                input
            ));
        }
        let g = ConvGeometry {
            input,
            out_channels,
            kernel,
            stride,
        };
        let (h, w) = g.out_hw();
        out.push(g);
        input = [out_channels, h, w];
    }
    Ok([out[0], out[1], out[2]])
}

/// Width of the flattened output of the last convolution (3136 for 84×84 inputs).
pub fn flat_dim(shape: [usize; 3]) -> Result<usize, String> {
    let last = geometry(shape)?[2];
    let (h, w) = last.out_hw();
    Ok(last.out_channels * h * w)
}

/// The im2col gather index of one convolution over a batch-last input (`C·H·W` rows): row
/// `((c·k + ky)·k + kx)·(H'·W') + oy·W' + ox` of the patch matrix is input row
/// `c·H·W + (oy·s + ky)·W + (ox·s + kx)`.
pub fn patch_index(g: &ConvGeometry) -> Vec<u32> {
    let [c_in, h_in, w_in] = g.input;
    let (h_out, w_out) = g.out_hw();
    let (k, s) = (g.kernel, g.stride);
    let mut index = Vec::with_capacity(g.patch_len() * h_out * w_out);
    for c in 0..c_in {
        for ky in 0..k {
            for kx in 0..k {
                for oy in 0..h_out {
                    for ox in 0..w_out {
                        index.push((c * h_in * w_in + (oy * s + ky) * w_in + ox * s + kx) as u32);
                    }
                }
            }
        }
    }
    index
}

/// One convolution of the network description: its checkpoint prefix (`features.conv.{k}`),
/// its geometry and its init gain. The kernel is stored flattened, `(out, C·k·k)`.
#[derive(Clone, Debug, PartialEq)]
pub struct ConvLayer {
    /// Checkpoint prefix.
    pub name: String,
    /// Sizes of the convolution.
    pub geometry: ConvGeometry,
    /// Orthogonal-init gain of the flattened kernel.
    pub gain: f64,
}

impl ConvLayer {
    /// Checkpoint key of the flattened kernel.
    pub fn weight(&self) -> String {
        format!("{}.weight", self.name)
    }

    /// Checkpoint key of the bias.
    pub fn bias(&self) -> String {
        format!("{}.bias", self.name)
    }

    /// The flattened kernel as the linear layer `C·k·k → out` it is for init.
    pub fn as_linear(&self) -> LinearLayer {
        LinearLayer::new(
            self.name.clone(),
            self.geometry.patch_len(),
            self.geometry.out_channels,
            self.gain,
        )
    }
}

/// NatureCNN as data: the one description of its layers (names, shapes, gains) that the candle
/// extractor, the acting kernels and the fast trainer all build from.
#[derive(Clone, Debug, PartialEq)]
pub struct CnnLayout {
    /// The `[C, H, W]` input shape.
    pub shape: [usize; 3],
    /// The three convolutions, each followed by a ReLU.
    pub convs: Vec<ConvLayer>,
    /// The flattened features → 512, followed by a ReLU (`features.linear`).
    pub linear: LinearLayer,
}

impl CnnLayout {
    /// NatureCNN's layers for `[C, H, W]` images, or why the image is too small. Every layer
    /// has SB3's features-extractor gain √2.
    pub fn nature(shape: [usize; 3]) -> Result<Self, String> {
        let convs = geometry(shape)?
            .iter()
            .enumerate()
            .map(|(k, g)| ConvLayer {
                name: format!("{FEATURES}.conv.{k}"),
                geometry: *g,
                gain: TRUNK_GAIN,
            })
            .collect();
        let linear = LinearLayer::new(
            format!("{FEATURES}.linear"),
            flat_dim(shape)?,
            NATURE_CNN_DIM,
            TRUNK_GAIN,
        );
        Ok(Self { shape, convs, linear })
    }

    /// Every parameter's checkpoint key and shape, in layer order.
    pub fn params(&self) -> Vec<(String, Vec<usize>)> {
        let mut out = Vec::new();
        for c in &self.convs {
            let (o, pl) = (c.geometry.out_channels, c.geometry.patch_len());
            out.push((c.weight(), vec![o, pl]));
            out.push((c.bias(), vec![o]));
        }
        let l = &self.linear;
        out.push((l.weight(), vec![l.out, l.inp]));
        out.push((l.bias(), vec![l.out]));
        out
    }
}

/// One convolution as gather + GEMM.
#[derive(Clone, Debug)]
struct Conv {
    geometry: ConvGeometry,
    /// `(out, C·k·k)`.
    weight: Tensor,
    /// `(out, 1)`, broadcast over positions and the batch.
    bias: Tensor,
    /// [`patch_index`] as a u32 tensor.
    index: Tensor,
}

impl Conv {
    /// `x`: `(C·H·W, B)` → ReLU(conv(x)): `(out·H'·W', B)`.
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let batch = x.dim(1)?;
        let (h, w) = self.geometry.out_hw();
        let positions = h * w;
        let patches = x
            .index_select(&self.index, 0)?
            .reshape((self.geometry.patch_len(), positions * batch))?;
        let y = self.weight.matmul(&patches)?.broadcast_add(&self.bias)?.relu()?;
        y.reshape((self.geometry.out_channels * positions, batch))
    }
}

/// NatureCNN over raw frames (values 0..=255), `(B, C·H·W)` → `(B, 512)`.
#[derive(Clone, Debug)]
pub struct NatureCnn {
    shape: [usize; 3],
    convs: Vec<Conv>,
    linear: Linear,
}

impl NatureCnn {
    /// Builds the extractor for `[C, H, W]` images under `vb` (`features.*`), initialised by
    /// `factory`: orthogonal with gain √2 and zero biases (SB3 gives the features extractor
    /// √2), or PyTorch's default init.
    pub fn new(factory: &ParamFactory, vb: &VarBuilder, shape: [usize; 3]) -> candle_core::Result<Self> {
        let layout = CnnLayout::nature(shape).map_err(candle_core::Error::Msg)?;
        let mut convs = Vec::with_capacity(layout.convs.len());
        for conv in &layout.convs {
            let l = conv.as_linear();
            convs.push((conv.geometry, factory.linear(&vb.pp(&l.name), l.inp, l.out, l.gain)?));
        }
        let l = &layout.linear;
        let linear = factory.linear(&vb.pp(&l.name), l.inp, l.out, l.gain)?;
        Self::assemble(shape, convs, linear)
    }

    /// The extractor from named tensors (`features.*` keys, any float dtype; cast to `dtype`),
    /// for acting from received weights.
    pub fn from_tensors(
        get: &dyn Fn(&str) -> Option<Tensor>,
        shape: [usize; 3],
        dtype: DType,
    ) -> Result<Self, super::ModelError> {
        use super::ModelError;
        let layout = CnnLayout::nature(shape).map_err(ModelError::InvalidSpec)?;
        let fetch = |name: &str, dims: &[usize]| -> Result<Tensor, ModelError> {
            Ok(super::named_tensor::fetch(get, name, dims)?.to_dtype(dtype)?)
        };
        let mut convs = Vec::with_capacity(layout.convs.len());
        for conv in &layout.convs {
            let g = conv.geometry;
            let weight = fetch(&conv.weight(), &[g.out_channels, g.patch_len()])?;
            let bias = fetch(&conv.bias(), &[g.out_channels])?;
            convs.push((g, Linear::new(weight, Some(bias))));
        }
        let l = &layout.linear;
        let weight = fetch(&l.weight(), &[l.out, l.inp])?;
        let bias = fetch(&l.bias(), &[l.out])?;
        Ok(Self::assemble(shape, convs, Linear::new(weight, Some(bias)))?)
    }

    fn assemble(shape: [usize; 3], layers: Vec<(ConvGeometry, Linear)>, linear: Linear) -> candle_core::Result<Self> {
        let mut convs = Vec::with_capacity(layers.len());
        for (geometry, layer) in layers {
            let weight = layer.weight().clone();
            let bias = layer
                .bias()
                .ok_or_else(|| candle_core::Error::Msg("a NatureCNN convolution needs a bias".into()))?
                .reshape((geometry.out_channels, 1))?;
            let index = patch_index(&geometry);
            let len = index.len();
            let index = Tensor::from_vec(index, len, weight.device())?;
            convs.push(Conv {
                geometry,
                weight,
                bias,
                index,
            });
        }
        Ok(Self { shape, convs, linear })
    }

    /// The `[C, H, W]` input shape.
    pub fn shape(&self) -> [usize; 3] {
        self.shape
    }

    /// The device of the parameters.
    pub fn device(&self) -> &Device {
        self.linear.weight().device()
    }
}

impl Module for NatureCnn {
    /// `obs`: `(B, C·H·W)` raw pixel values, channel-first per sample → `(B, 512)`.
    fn forward(&self, obs: &Tensor) -> candle_core::Result<Tensor> {
        let dtype = self.linear.weight().dtype();
        // Batch-last, scaled to [0, 1] (SB3's `preprocess_obs` for image spaces).
        let mut x = obs.to_dtype(dtype)?.affine(1.0 / 255.0, 0.0)?.t()?.contiguous()?;
        for conv in &self.convs {
            x = conv.forward(&x)?;
        }
        // (C'·H'·W', B) is torch's channel-major flatten per sample.
        self.linear.forward(&x.t()?)?.relu()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_nn::VarMap;

    #[test]
    fn atari_geometry_is_natures() {
        let g = geometry([4, 84, 84]).unwrap();
        assert_eq!(g.map(|g| g.out_hw()), [(20, 20), (9, 9), (7, 7)]);
        assert_eq!(flat_dim([4, 84, 84]).unwrap(), 3136);
        assert!(geometry([4, 20, 84]).unwrap_err().contains("too small"));
    }

    /// Direct convolution in f64, torch's semantics: `y[o, oy, ox] = b[o] + Σ w[o, c, ky, kx] ·
    /// x[c, oy·s + ky, ox·s + kx]`, then ReLU.
    fn direct_conv(x: &[f64], g: &ConvGeometry, w: &[f64], b: &[f64]) -> Vec<f64> {
        let [c_in, h_in, w_in] = g.input;
        let (h_out, w_out) = g.out_hw();
        let k = g.kernel;
        let mut y = vec![0.0; g.out_channels * h_out * w_out];
        for o in 0..g.out_channels {
            for oy in 0..h_out {
                for ox in 0..w_out {
                    let mut acc = b[o];
                    for c in 0..c_in {
                        for ky in 0..k {
                            for kx in 0..k {
                                let wi = ((o * c_in + c) * k + ky) * k + kx;
                                let xi = (c * h_in + oy * g.stride + ky) * w_in + ox * g.stride + kx;
                                acc += w[wi] * x[xi];
                            }
                        }
                    }
                    y[(o * h_out + oy) * w_out + ox] = acc.max(0.0);
                }
            }
        }
        y
    }

    #[test]
    fn forward_matches_direct_convolution() -> candle_core::Result<()> {
        // A small image keeps the f64 reference fast: 2×40×36 → 9×8 → 3×3 → 1×1.
        let shape = [2, 40, 36];
        let varmap = VarMap::new();
        let factory = ParamFactory::new(&varmap, 3, DType::F64, &Device::Cpu).with_ortho_init(false);
        let cnn = NatureCnn::new(&factory, &factory.var_builder(), shape)?;
        let per = shape.iter().product::<usize>();
        let batch = 3;
        let obs: Vec<f64> = (0..batch * per).map(|i| ((i * 7919) % 256) as f64).collect();
        let got = cnn
            .forward(&Tensor::from_vec(obs.clone(), (batch, per), &Device::Cpu)?)?
            .to_vec2::<f64>()?;
        let data = varmap.data().lock().unwrap();
        let param = |name: &str| data[name].as_tensor().flatten_all().unwrap().to_vec1::<f64>().unwrap();
        let layout = CnnLayout::nature(shape).unwrap();
        for (b, row) in got.iter().enumerate() {
            let mut x: Vec<f64> = obs[b * per..(b + 1) * per].iter().map(|v| v / 255.0).collect();
            for conv in &layout.convs {
                x = direct_conv(&x, &conv.geometry, &param(&conv.weight()), &param(&conv.bias()));
            }
            let w = param("features.linear.weight");
            let bias = param("features.linear.bias");
            assert_eq!(row.len(), NATURE_CNN_DIM);
            for (o, got) in row.iter().enumerate() {
                let want = (bias[o] + x.iter().enumerate().map(|(i, v)| w[o * x.len() + i] * v).sum::<f64>()).max(0.0);
                assert!((got - want).abs() < 1e-12, "sample {b} out {o}: {got} vs {want}");
            }
        }
        Ok(())
    }

    #[test]
    fn gradients_match_finite_differences() -> candle_core::Result<()> {
        // L = Σ_o c_o·f_o(x) with fixed c: d L / d θ by backprop against central differences, for
        // entries of every layer (the gather's scatter-add backward included).
        let shape = [2, 40, 36];
        let varmap = VarMap::new();
        let factory = ParamFactory::new(&varmap, 5, DType::F64, &Device::Cpu);
        let cnn = NatureCnn::new(&factory, &factory.var_builder(), shape)?;
        // Biases away from zero so some ReLUs are active with orthogonal init's zero biases.
        for (name, var) in varmap.data().lock().unwrap().iter() {
            if name.ends_with("bias") {
                var.set(&var.as_tensor().affine(0.0, 0.05)?)?;
            }
        }
        let per = shape.iter().product::<usize>();
        let obs: Vec<f64> = (0..2 * per).map(|i| ((i * 7919 + 13) % 256) as f64).collect();
        let obs = Tensor::from_vec(obs, (2, per), &Device::Cpu)?;
        let weights: Vec<f64> = (0..NATURE_CNN_DIM)
            .map(|o| ((o * 37 % 17) as f64 - 8.0) / 8.0)
            .collect();
        let weights = Tensor::from_vec(weights, (1, NATURE_CNN_DIM), &Device::Cpu)?;
        let loss =
            |cnn: &NatureCnn| -> candle_core::Result<Tensor> { cnn.forward(&obs)?.broadcast_mul(&weights)?.sum_all() };
        let grads = loss(&cnn)?.backward()?;
        let data = varmap.data().lock().unwrap();
        let mut checked = 0;
        for name in [
            "features.conv.0.weight",
            "features.conv.1.weight",
            "features.conv.2.bias",
            "features.linear.weight",
        ] {
            let var = &data[name];
            let grad = grads.get(var.as_tensor()).expect("every layer gets a gradient");
            let grad = grad.flatten_all()?.to_vec1::<f64>()?;
            let base = var.as_tensor().flatten_all()?.to_vec1::<f64>()?;
            for i in (0..base.len()).step_by(base.len() / 5 + 1) {
                let eps = 1e-6;
                let at = |delta: f64| -> candle_core::Result<f64> {
                    let mut w = base.clone();
                    w[i] += delta;
                    var.set(&Tensor::from_vec(w, var.as_tensor().shape(), &Device::Cpu)?)?;
                    loss(&cnn)?.to_scalar::<f64>()
                };
                let numeric = (at(eps)? - at(-eps)?) / (2.0 * eps);
                var.set(&Tensor::from_vec(base.clone(), var.as_tensor().shape(), &Device::Cpu)?)?;
                let scale = numeric.abs().max(grad[i].abs()).max(1e-3);
                assert!(
                    (numeric - grad[i]).abs() / scale < 1e-5,
                    "{name}[{i}]: backprop {} vs numeric {numeric}",
                    grad[i]
                );
                checked += 1;
            }
        }
        assert!(checked >= 16);
        Ok(())
    }
}
