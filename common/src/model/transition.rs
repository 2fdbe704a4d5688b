//! The option transition model (ARCHITECTURE.md, "The option policy network"):
//! `π_ψ(·|s,a,z) = (1−1e−8)·[(1−g)·I + g·softmax_{z'}(Linear(m))] + 1e−8/n`,
//! with the switch gate `g = σ(Linear(m → 1) + b_g)` (b_g = `options.switch_bias`, −1 by default) and the feature-mixer output
//! `m = [x, h_L]`, `x = [trunk(s), embed(a)]`, `h_1 = act(W_1·x)`, `h_k = act(W_k·[x, h_{k−1}])`.
//!
//! `act` is the spec's activation, as in the trunks: the paper's code passes its one
//! `activation_fn` to the feature mixer too, so rl-zoo's ReLU entries make the mixer ReLU.
//! The identity term makes options sticky at initialisation (the gate starts near σ(−1)).
//! Its layers and their names: [`super::layout::TransitionLayout`].

use candle_core::{DType, Module, Tensor, D};
use candle_nn::Linear;

use super::activation::Activation;
use super::layout::TransitionLayers;
use super::mlp::Mlp;
use super::spec::{ActionKind, PolicySpec};

/// Weight of the uniform smoothing that keeps every π_ψ entry strictly positive.
pub const PSI_SMOOTHING: f64 = 1e-8;

/// π_ψ(z' | s, a, z) as a network: its own trunk, the feature mixer and the two heads.
#[derive(Clone, Debug)]
pub struct TransitionModel {
    n: usize,
    kind: ActionKind,
    activation: Activation,
    switch_bias: f64,
    trunk: Mlp,
    mixer: Vec<Linear>,
    logits: Linear,
    gate: Linear,
}

impl TransitionModel {
    /// π_ψ for `spec`'s options, actions, activation and switch bias over `layers` (built from
    /// the spec's [`super::layout::TransitionLayout`]).
    pub fn new(spec: &PolicySpec, layers: TransitionLayers<Mlp, Linear>) -> Self {
        let TransitionLayers {
            trunk,
            mixer,
            logits,
            gate,
        } = layers;
        Self {
            n: spec.n_options,
            kind: spec.action_kind(),
            activation: spec.activation,
            switch_bias: spec.switch_bias,
            trunk,
            mixer,
            logits,
            gate,
        }
    }

    /// π_ψ(z' | s, a, z) for features (B × feature_dim) and actions → (B, n, n), rows over z'.
    pub fn forward(&self, feats: &Tensor, actions: &Tensor) -> candle_core::Result<Tensor> {
        let batch = feats.dim(0)?;
        let n = self.n;
        let trunk_out = self.trunk.forward(feats)?;
        let a_embed = embed_actions(self.kind, actions, feats.dtype())?;
        let x = Tensor::cat(&[&trunk_out, &a_embed], 1)?;
        let mut h = self.activation.apply(&self.mixer[0].forward(&x)?)?;
        for layer in &self.mixer[1..] {
            h = self.activation.apply(&layer.forward(&Tensor::cat(&[&x, &h], 1)?)?)?;
        }
        let m = Tensor::cat(&[&x, &h], 1)?;
        let switch = candle_nn::ops::softmax(&self.logits.forward(&m)?.reshape((batch, n, n))?, D::Minus1)?;
        let gate =
            candle_nn::ops::sigmoid(&self.gate.forward(&m)?.affine(1.0, self.switch_bias)?)?.reshape((batch, 1, 1))?;
        let stay = gate.affine(-1.0, 1.0)?;
        let eye = Tensor::eye(n, feats.dtype(), feats.device())?.unsqueeze(0)?;
        let psi = eye.broadcast_mul(&stay)?.add(&switch.broadcast_mul(&gate)?)?;
        psi.affine(1.0 - PSI_SMOOTHING, PSI_SMOOTHING / n as f64)
    }

    /// The trunk, for the inference mirror.
    pub fn trunk(&self) -> &Mlp {
        &self.trunk
    }
}

/// Discrete action indices (B, u32) from a (B) or (B, 1) tensor of any dtype.
pub fn discrete_indices(actions: &Tensor) -> candle_core::Result<Tensor> {
    let idx = match actions.rank() {
        1 => actions.clone(),
        2 if actions.dim(1)? == 1 => actions.squeeze(1)?,
        _ => candle_core::bail!(
            "discrete actions must have shape (B) or (B, 1), got {:?}",
            actions.shape()
        ),
    };
    idx.to_dtype(DType::U32)
}

/// One-hot rows (B, k) in `dtype` for u32 indices (B); out-of-range indices give a zero row.
pub fn one_hot(idx: &Tensor, k: usize, dtype: DType) -> candle_core::Result<Tensor> {
    let classes = Tensor::arange(0u32, k as u32, idx.device())?.unsqueeze(0)?;
    idx.unsqueeze(1)?.broadcast_eq(&classes)?.to_dtype(dtype)
}

/// The transition model's action embedding: one-hot for discrete actions, the raw vector
/// (B, dim) for continuous ones.
pub fn embed_actions(kind: ActionKind, actions: &Tensor, dtype: DType) -> candle_core::Result<Tensor> {
    match kind {
        ActionKind::Discrete(k) => one_hot(&discrete_indices(actions)?, k, dtype),
        ActionKind::Continuous(dim) => continuous_actions(actions, dim, dtype),
    }
}

/// Continuous actions as (B, dim) in `dtype`; a (B) tensor is accepted when dim = 1.
pub fn continuous_actions(actions: &Tensor, dim: usize, dtype: DType) -> candle_core::Result<Tensor> {
    let a = match (actions.rank(), dim) {
        (1, 1) => actions.unsqueeze(1)?,
        (2, _) if actions.dim(1)? == dim => actions.clone(),
        _ => candle_core::bail!(
            "continuous actions must have shape (B, {dim}), got {:?}",
            actions.shape()
        ),
    };
    a.to_dtype(dtype)
}
