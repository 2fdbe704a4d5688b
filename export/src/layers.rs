//! The network's layers as ONNX operators, weights read by checkpoint key through the one
//! description of the network ([`NetLayout`](soap_common::model::NetLayout),
//! [`CnnLayout`]), so the graph computes what the acting mirror computes.
use candle_core::Tensor;
use soap_common::model::layout::{LinearLayer, TrunkLayout};
use soap_common::model::named_tensor::read;
use soap_common::model::nature_cnn::CnnLayout;
use soap_common::model::{Activation, Features, PolicySpec};
use soap_common::normalize::vec_normalize::{CLIP_OBS, EPSILON};
use soap_envs::Space;

use crate::graph::{Attr, Graph};
use crate::ExportError;

/// A checkpoint's tensors by name.
pub type Params<'a> = &'a dyn Fn(&str) -> Option<Tensor>;

/// `x·Wᵀ + b` for `layer` (`x` is B × inp).
pub fn linear(g: &mut Graph, p: Params, x: &str, layer: &LinearLayer) -> Result<String, ExportError> {
    let w = read(p, &layer.weight(), &[layer.out, layer.inp])?;
    let b = read(p, &layer.bias(), &[layer.out])?;
    let w = g.f32s(&[layer.out, layer.inp], w);
    let b = g.f32s(&[layer.out], b);
    Ok(g.op("Gemm", &[x, &w, &b], vec![("transB", Attr::Int(1))]))
}

/// The activation `act` applied to `x`.
pub fn activate(g: &mut Graph, x: &str, act: Activation) -> String {
    match act {
        Activation::Tanh => g.op("Tanh", &[x], vec![]),
        Activation::Relu => g.op("Relu", &[x], vec![]),
    }
}

/// An MLP trunk: every layer followed by the activation; no layers is `x` itself.
pub fn trunk(g: &mut Graph, p: Params, x: &str, t: &TrunkLayout) -> Result<String, ExportError> {
    let mut h = x.to_owned();
    for layer in &t.layers {
        let z = linear(g, p, &h, layer)?;
        h = activate(g, &z, t.activation);
    }
    Ok(h)
}

/// The observation normaliser, frozen: `clip((o − μ) / sqrt(σ² + ε), −10, 10)` in float64,
/// as SB3's `VecNormalize` (and the acting loop) computes it, then cast to float32.
pub fn normalize(g: &mut Graph, obs: &str, mean: &[f64], var: &[f64]) -> String {
    let dims = [mean.len()];
    let std: Vec<f64> = var.iter().map(|v| (v + EPSILON).sqrt()).collect();
    let (mean, std) = (g.f64s(&dims, mean.to_vec()), g.f64s(&dims, std));
    let (lo, hi) = (g.f64s(&[], vec![-CLIP_OBS]), g.f64s(&[], vec![CLIP_OBS]));
    let wide = g.op("Cast", &[obs], vec![("to", Attr::Int(11))]);
    let centred = g.op("Sub", &[&wide, &mean], vec![]);
    let scaled = g.op("Div", &[&centred, &std], vec![]);
    let clipped = g.op("Clip", &[&scaled, &lo, &hi], vec![]);
    g.op("Cast", &[&clipped], vec![("to", Attr::Int(1))])
}

/// The features every trunk reads: a discrete observation one-hot (B × 1 indices), a Box as it
/// is (B × dim), frames (B × C × H × W, 0..255) through the NatureCNN.
pub fn features(g: &mut Graph, p: Params, obs: &str, spec: &PolicySpec) -> Result<String, ExportError> {
    match (spec.features, &spec.obs_space) {
        (Features::NatureCnn { shape }, _) => nature_cnn(g, p, obs, shape),
        (Features::Flatten, Space::Discrete(k)) => Ok(one_hot(g, obs, *k)),
        (Features::Flatten, Space::Box { .. }) => Ok(obs.to_owned()),
    }
}

/// The one-hot rows (B × k) of B indices given as B × 1 floats (or as B int64); an index out
/// of `0..k` gives a zero row, as in the acting mirror.
pub fn one_hot(g: &mut Graph, index: &str, k: usize) -> String {
    let index = g.op("Cast", &[index], vec![("to", Attr::Int(7))]);
    let index = g.reshape(&index, &[-1, 1]);
    let range = g.i64s(&[1, k], (0..k as i64).collect());
    let hot = g.bin("Equal", &index, &range);
    g.op("Cast", &[&hot], vec![("to", Attr::Int(1))])
}

/// NatureCNN: `x = obs/255`, three convolutions with ReLU, torch's channel-major flatten, then
/// the linear layer to 512 with ReLU.
fn nature_cnn(g: &mut Graph, p: Params, obs: &str, shape: [usize; 3]) -> Result<String, ExportError> {
    let layout = CnnLayout::nature(shape).map_err(ExportError::Unsupported)?;
    let scale = g.scalar(1.0 / 255.0);
    let mut x = g.op("Mul", &[obs, &scale], vec![]);
    for conv in &layout.convs {
        let geo = conv.geometry;
        let (o, c, k) = (geo.out_channels, geo.input[0], geo.kernel);
        let w = read(p, &conv.weight(), &[o, geo.patch_len()])?;
        let b = read(p, &conv.bias(), &[o])?;
        let (w, b) = (g.f32s(&[o, c, k, k], w), g.f32s(&[o], b));
        let s = geo.stride as i64;
        let y = g.op(
            "Conv",
            &[&x, &w, &b],
            vec![
                ("kernel_shape", Attr::Ints(vec![k as i64, k as i64])),
                ("strides", Attr::Ints(vec![s, s])),
            ],
        );
        x = g.op("Relu", &[&y], vec![]);
    }
    let flat = g.op("Flatten", &[&x], vec![("axis", Attr::Int(1))]);
    let z = linear(g, p, &flat, &layout.linear)?;
    Ok(g.op("Relu", &[&z], vec![]))
}
