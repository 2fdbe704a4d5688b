//! The option policy in candle (ARCHITECTURE.md, "The option policy network"; paper eq. 17): the joint option policy
//! `p_Θ(a, z' | s, z) = π_θ(a | s, z) · π_ψ(z' | s, a, z)` and the option values `V_φ(s, z)`.
//!
//! Three separate trunks on the features (policy, value, transition), each with its own widths
//! and the spec's activation (tanh or ReLU). The action head is Linear(pi_out → n·|A|) logits
//! (discrete) or Linear(pi_out → n·dim) means with a state-independent `log_std` (n, dim)
//! (continuous); the value head is Linear(vf_out → n). The layers, their checkpoint keys and
//! init gains are those of [`NetLayout`].

use candle_core::{DType, Device, Module, Tensor, D};
use candle_nn::{Linear, VarMap};

use super::init::ParamFactory;
use super::layout::{NetLayers, NetLayout, LOG_STD};
use super::lstm_policy::RecurrentLstms;
use super::mlp::Mlp;
use super::nature_cnn::NatureCnn;
use super::option_critic::OptionCriticHeads;
use super::spec::{ActionKind, Features, PolicySpec};
use super::transition::{continuous_actions, discrete_indices, one_hot, TransitionModel};

/// ½·ln(2π), the Gaussian normaliser per action dimension.
const HALF_LN_2PI: f64 = 0.918_938_533_204_672_7;

/// The option policy: sub-policies, option values and the option transition model, with
/// parameters in a caller-owned [`VarMap`] so the optimiser and checkpoints see them by name.
#[derive(Clone, Debug)]
pub struct OptionPolicy {
    spec: PolicySpec,
    dtype: DType,
    device: Device,
    policy_trunk: Mlp,
    action_head: Linear,
    log_std: Option<Tensor>,
    value_trunk: Mlp,
    value_head: Linear,
    transition: Option<TransitionModel>,
    option_critic: Option<OptionCriticHeads>,
    /// The actor and critic LSTMs in front of the trunks (`ppo-lstm`, docs/comparison-algorithms.md, "The LSTM
    /// network").
    lstm: Option<RecurrentLstms>,
    /// The shared image features extractor (CnnPolicy); `None` for flattened observations.
    cnn: Option<NatureCnn>,
}

impl OptionPolicy {
    /// Builds the layers on `varmap` and initialises every parameter from `seed`, f32: orthogonal
    /// (gains √2 trunks, 0.01 action head, 1.0 value head and transition model; zero biases), or
    /// PyTorch's default `nn.Linear` init for every layer when `spec.ortho_init` is false.
    pub fn new(spec: &PolicySpec, varmap: &VarMap, seed: u64) -> candle_core::Result<Self> {
        Self::new_with_dtype(spec, varmap, seed, DType::F32)
    }

    /// As [`OptionPolicy::new`] with parameters in `dtype` (f64 for gradient-check tests).
    pub fn new_with_dtype(spec: &PolicySpec, varmap: &VarMap, seed: u64, dtype: DType) -> candle_core::Result<Self> {
        Self::new_on(spec, varmap, seed, dtype, &Device::Cpu)
    }

    /// As [`OptionPolicy::new_with_dtype`] with the parameters on `device` (a CUDA GPU for
    /// `learner --device cuda`). The initial values are drawn on the host from `seed` and then
    /// copied, so a seed gives the same initial parameters on every device.
    pub fn new_on(
        spec: &PolicySpec,
        varmap: &VarMap,
        seed: u64,
        dtype: DType,
        device: &Device,
    ) -> candle_core::Result<Self> {
        spec.validate().map_err(|e| candle_core::Error::Msg(e.to_string()))?;
        let device = device.clone();
        let factory = ParamFactory::new(varmap, seed, dtype, &device).with_ortho_init(spec.ortho_init);
        let root = factory.var_builder();
        let feat = spec.feature_dim();

        let layout = NetLayout::of(spec);
        let NetLayers {
            policy: policy_trunk,
            action_head,
            value: value_trunk,
            value_head,
            transition,
        } = layout.build(|t| Mlp::new(&factory, t), |l| factory.linear_layer(l))?;
        let log_std = match layout.log_std {
            None => None,
            Some([n, dim]) => Some(factory.set(&root, LOG_STD, &[n, dim], vec![0.0; n * dim])?),
        };
        let transition = transition.map(|layers| TransitionModel::new(spec, layers));
        let option_critic = match &layout.option_critic {
            Some(oc) => Some(OptionCriticHeads::new(&factory, oc)?),
            None => None,
        };
        let lstm = match spec.lstm_hidden_size {
            0 => None,
            hidden => Some(RecurrentLstms::new(
                &factory,
                &root,
                seed,
                feat,
                hidden,
                spec.critic_lstm,
            )?),
        };
        let cnn = match spec.features {
            Features::Flatten => None,
            Features::NatureCnn { shape } => Some(NatureCnn::new(&factory, &root, shape)?),
        };
        Ok(Self {
            spec: spec.clone(),
            dtype,
            device,
            policy_trunk,
            action_head,
            log_std,
            value_trunk,
            value_head,
            transition,
            option_critic,
            lstm,
            cnn,
        })
    }

    /// The actor and critic LSTMs of a recurrent net; `None` for the feed-forward ones. Their
    /// outputs are what [`OptionPolicy::action_dist`] and [`OptionPolicy::values`] then read.
    pub fn lstm(&self) -> Option<&RecurrentLstms> {
        self.lstm.as_ref()
    }

    /// The spec the layers were built from.
    pub fn spec(&self) -> &PolicySpec {
        &self.spec
    }

    /// Parameter dtype (f32 unless built with [`OptionPolicy::new_with_dtype`]).
    pub fn dtype(&self) -> DType {
        self.dtype
    }

    /// Device of the parameters (always the CPU).
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Raw observations (B × raw_dim, any float dtype; discrete obs as index) → features
    /// (B × feature_dim) in the model dtype, one-hot where discrete (out-of-range → zero row),
    /// the NatureCNN's 512 outputs for image observations.
    pub fn features(&self, obs: &Tensor) -> candle_core::Result<Tensor> {
        let raw = self.spec.raw_obs_dim();
        let obs = match obs.rank() {
            1 if raw == 1 => obs.unsqueeze(1)?,
            2 if obs.dim(1)? == raw => obs.clone(),
            _ => candle_core::bail!("observations must have shape (B, {raw}), got {:?}", obs.shape()),
        };
        if let Some(cnn) = &self.cnn {
            return cnn.forward(&obs);
        }
        match self.spec.obs_space {
            soap_envs::Space::Discrete(k) => one_hot(&discrete_indices(&obs)?, k, self.dtype),
            soap_envs::Space::Box { .. } => obs.to_dtype(self.dtype),
        }
    }

    /// Per-option log π_θ(a | s, z) for given actions (discrete: u32 (B); continuous: (B, dim))
    /// → (B, n), and per-option entropies H(π_θ(·|s,z)) (B, n).
    pub fn log_prob_entropy(&self, feats: &Tensor, actions: &Tensor) -> candle_core::Result<(Tensor, Tensor)> {
        let dist = self.action_dist(feats)?;
        let (batch, n, _) = dist.dims3()?;
        match (self.spec.action_kind(), &self.log_std) {
            (ActionKind::Discrete(_), _) => {
                let idx = discrete_indices(actions)?
                    .reshape((batch, 1, 1))?
                    .broadcast_as((batch, n, 1))?
                    .contiguous()?;
                let log_prob = dist.gather(&idx, 2)?.squeeze(2)?;
                let entropy = dist.exp()?.mul(&dist)?.sum(D::Minus1)?.neg()?;
                Ok((log_prob, entropy))
            }
            (ActionKind::Continuous(dim), Some(log_std)) => {
                let a = continuous_actions(actions, dim, self.dtype)?.unsqueeze(1)?;
                let z = a.broadcast_sub(&dist)?.broadcast_div(&log_std.exp()?.unsqueeze(0)?)?;
                // log N(a; μ, σ) = −½z² − log σ − ½ln 2π, summed over dimensions.
                let log_prob = z
                    .sqr()?
                    .affine(-0.5, -HALF_LN_2PI)?
                    .broadcast_sub(&log_std.unsqueeze(0)?)?
                    .sum(D::Minus1)?;
                let entropy = log_std
                    .affine(1.0, 0.5 + HALF_LN_2PI)?
                    .sum(D::Minus1)?
                    .unsqueeze(0)?
                    .broadcast_as((batch, n))?;
                Ok((log_prob, entropy.contiguous()?))
            }
            (ActionKind::Continuous(_), None) => {
                candle_core::bail!("continuous policy without log_std")
            }
        }
    }

    /// Per-option action distribution parameters: discrete → log-softmax logits (B, n, |A|);
    /// continuous → means (B, n, dim).
    pub fn action_dist(&self, feats: &Tensor) -> candle_core::Result<Tensor> {
        let batch = feats.dim(0)?;
        let out = self.action_head.forward(&self.policy_trunk.forward(feats)?)?;
        let out = out.reshape((batch, self.spec.n_options, self.spec.action_params()))?;
        match self.spec.action_kind() {
            ActionKind::Discrete(_) => candle_nn::ops::log_softmax(&out, D::Minus1),
            ActionKind::Continuous(_) => Ok(out),
        }
    }

    /// The state-independent log standard deviation (n, dim); `None` for discrete actions.
    pub fn log_std(&self) -> Option<Tensor> {
        self.log_std.clone()
    }

    /// Option values V(s, z) → (B, n).
    pub fn values(&self, feats: &Tensor) -> candle_core::Result<Tensor> {
        self.value_head.forward(&self.value_trunk.forward(feats)?)
    }

    /// π_ψ(z' | s, a, z) → (B, n, n), rows over z' summing to 1; the identity when the spec has
    /// no transition model.
    pub fn transition(&self, feats: &Tensor, actions: &Tensor) -> candle_core::Result<Tensor> {
        match &self.transition {
            Some(model) => model.forward(feats, actions),
            None => {
                let batch = feats.dim(0)?;
                let n = self.spec.n_options;
                Tensor::eye(n, self.dtype, &self.device)?
                    .unsqueeze(0)?
                    .broadcast_as((batch, n, n))?
                    .contiguous()
            }
        }
    }

    /// PPOC/DAC: `(log π_Ω(·|s)` (B, n), `β` (B, 1) or (B, n)) from the option-critic heads
    /// (docs/comparison-algorithms.md, "The option-critic network"); an error for a spec without them.
    pub fn option_critic(&self, feats: &Tensor) -> candle_core::Result<(Tensor, Tensor)> {
        match &self.option_critic {
            Some(heads) => heads.forward(feats),
            None => candle_core::bail!("this model has no option-critic heads (spec.option_critic is None)"),
        }
    }

    /// The joint option policy p_Θ(a, z' | s, z) = π_θ(a|s,z)·π_ψ(z'|s,a,z) → (B, n, n), with the
    /// per-option log π_θ (B, n) and entropies (B, n) it was built from.
    pub fn joint(&self, feats: &Tensor, actions: &Tensor) -> candle_core::Result<(Tensor, Tensor, Tensor)> {
        let (log_prob, entropy) = self.log_prob_entropy(feats, actions)?;
        let psi = self.transition(feats, actions)?;
        let joint = psi.broadcast_mul(&log_prob.exp()?.unsqueeze(2)?)?;
        Ok((joint, log_prob, entropy))
    }
}
