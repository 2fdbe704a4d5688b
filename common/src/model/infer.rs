//! A plain-f32 mirror of [`OptionPolicy`](super::OptionPolicy) for acting: the same
//! `π_θ(a|s,z)`, `V(s,z)` and `π_ψ(z'|s,a,z)` as loops over slices.
//!
//! Batch-1..8 candle calls cost 5–80 µs each; an actor stepping 100k+ env steps/s cannot
//! afford them. Weights are copied out of a [`VarMap`] (or a name → tensor map decoded from
//! safetensors) by checkpoint key into the layers of [`crate::layers`]; scratch buffers are
//! reused, so after warm-up a step allocates nothing.

use std::cell::RefCell;
use std::collections::HashMap;
use std::sync::Mutex;

use candle_core::Tensor;
use candle_nn::VarMap;

use super::cnn_infer::CnnMirror;
use super::layout::{NetLayers, NetLayout, TransitionLayers, LOG_STD};
use super::lstm_infer::LstmPairF32;
use super::named_tensor::read;
use super::option_critic_infer::OptionCriticMirror;
use super::spec::{ActionKind, Features, ModelError, PolicySpec};
use super::transition::PSI_SMOOTHING;
use crate::layers::{ActingParams, Linear, Trunk};
use soap_envs::Space;

/// The transition model's layers.
type TransitionHead = TransitionLayers<Trunk, Linear>;

/// Reusable per-call buffers.
#[derive(Default, Debug)]
struct Scratch {
    feat: Vec<f32>,
    tmp: Vec<f32>,
    hidden: Vec<f32>,
    x: Vec<f32>,
    h: Vec<f32>,
    xh: Vec<f32>,
    logits: Vec<f32>,
    gate: Vec<f32>,
    /// LSTM gate pre-activations, a state copy and the critic's output (recurrent nets).
    gates: Vec<f32>,
    state: Vec<f32>,
    critic_latent: Vec<f32>,
    /// The NatureCNN's features of the whole batch (B × 512), computed once per call.
    batch_feat: Vec<f32>,
}

/// Scratch buffers for concurrent callers (acting lanes share one net): a call takes one, a
/// fresh one when every one is in use, and gives it back when done.
#[derive(Debug, Default)]
struct ScratchPool(Mutex<Vec<Scratch>>);

impl ScratchPool {
    /// A scratch for the length of one call.
    fn get(&self) -> PooledScratch<'_> {
        let scratch = self.free().pop().unwrap_or_default();
        PooledScratch { pool: self, scratch }
    }

    fn free(&self) -> std::sync::MutexGuard<'_, Vec<Scratch>> {
        self.0.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// A scratch taken from a [`ScratchPool`], returned to it when dropped.
struct PooledScratch<'a> {
    pool: &'a ScratchPool,
    scratch: Scratch,
}

impl std::ops::Deref for PooledScratch<'_> {
    type Target = Scratch;
    fn deref(&self) -> &Scratch {
        &self.scratch
    }
}

impl std::ops::DerefMut for PooledScratch<'_> {
    fn deref_mut(&mut self) -> &mut Scratch {
        &mut self.scratch
    }
}

impl Drop for PooledScratch<'_> {
    fn drop(&mut self) {
        let scratch = std::mem::take(&mut self.scratch);
        self.pool.free().push(scratch);
    }
}

/// Outputs of [`InferenceNet::act_step`], reused between calls.
#[derive(Clone, Debug, Default)]
pub struct ActOut {
    /// Number of samples B of the last call.
    pub batch: usize,
    /// Discrete: per-option action log-probabilities (B × n × |A|); continuous: means (B × n × dim).
    pub dist: Vec<f32>,
    /// Continuous: log standard deviations (n × dim); empty for discrete actions.
    pub log_std: Vec<f32>,
    /// Option values V(s, z) (B × n).
    pub values: Vec<f32>,
    /// PPOC/DAC: the option policy π_Ω(z|s) as probabilities (B × n); empty otherwise.
    pub omega: Vec<f32>,
    /// PPOC: β(s) (B × 1); DAC: β(s, z) (B × n); empty otherwise.
    pub beta: Vec<f32>,
    /// Transition-trunk output of the last call (B × transition_out), for [`InferenceNet::transition_after_act`].
    transition_trunk: Vec<f32>,
}

/// Plain-f32 forward of the option policy for actors.
#[derive(Debug)]
pub struct InferenceNet {
    spec: PolicySpec,
    /// Every layer's weights and biases, where the layers below point.
    params: ActingParams,
    policy: Trunk,
    action_head: Linear,
    log_std: Vec<f32>,
    value: Trunk,
    value_head: Linear,
    transition: Option<TransitionHead>,
    scratch: ScratchPool,
    option_critic: Option<OptionCriticMirror>,
    /// `ppo-lstm`'s actor and critic LSTMs in front of the trunks (docs/comparison-algorithms.md, "PPO-LSTM").
    lstm: Option<LstmPairF32>,
    /// The image features extractor, on the fast path's kernels.
    cnn: Option<CnnMirror>,
}

impl Clone for InferenceNet {
    fn clone(&self) -> Self {
        Self {
            spec: self.spec.clone(),
            params: self.params.clone(),
            policy: self.policy.clone(),
            action_head: self.action_head.clone(),
            log_std: self.log_std.clone(),
            value: self.value.clone(),
            value_head: self.value_head.clone(),
            transition: self.transition.clone(),
            scratch: ScratchPool::default(),
            option_critic: self.option_critic.clone(),
            lstm: self.lstm.clone(),
            cnn: self.cnn.clone(),
        }
    }
}

impl InferenceNet {
    /// Copies the weights named by `spec` out of `varmap` (any float dtype, cast to f32).
    pub fn from_varmap(spec: &PolicySpec, varmap: &VarMap) -> Result<Self, ModelError> {
        let data = varmap
            .data()
            .lock()
            .map_err(|_| ModelError::InvalidSpec("VarMap mutex poisoned".into()))?;
        Self::from_fn(spec, &|name| data.get(name).map(|v| v.as_tensor().clone()))
    }

    /// Copies the weights out of a name → tensor map (e.g. `candle_core::safetensors::load_buffer`).
    pub fn from_tensors(spec: &PolicySpec, tensors: &HashMap<String, Tensor>) -> Result<Self, ModelError> {
        Self::from_fn(spec, &|name| tensors.get(name).cloned())
    }

    fn from_fn(spec: &PolicySpec, get: &dyn Fn(&str) -> Option<Tensor>) -> Result<Self, ModelError> {
        spec.validate()?;
        let feat = spec.feature_dim();
        let layout = NetLayout::of(spec);
        let log_std = match layout.log_std {
            None => Vec::new(),
            Some(shape) => read(get, LOG_STD, &shape)?,
        };
        let params = RefCell::new(ActingParams::default());
        let NetLayers {
            policy,
            action_head,
            value,
            value_head,
            transition,
        } = layout.build(
            |t| params.borrow_mut().trunk(get, t),
            |l| params.borrow_mut().linear(get, l),
        )?;
        let mut params = params.into_inner();
        let option_critic = match &layout.option_critic {
            Some(oc) => Some(OptionCriticMirror::load(get, &mut params, oc)?),
            None => None,
        };
        let lstm = match spec.lstm_hidden_size {
            0 => None,
            hidden => Some(LstmPairF32::load(get, &mut params, feat, hidden, spec.critic_lstm)?),
        };
        Ok(Self {
            spec: spec.clone(),
            params,
            policy,
            action_head,
            log_std,
            value,
            value_head,
            transition,
            scratch: ScratchPool::default(),
            option_critic,
            lstm,
            cnn: match spec.features {
                Features::Flatten => None,
                Features::NatureCnn { shape } => Some(CnnMirror::from_tensors(get, shape)?),
            },
        })
    }

    /// The spec the mirror was built from.
    pub fn spec(&self) -> &PolicySpec {
        &self.spec
    }

    /// Whether the net carries a recurrent state (`ppo-lstm`): act with
    /// [`InferenceNet::act_recurrent`] then, not [`InferenceNet::act_step`].
    pub fn is_recurrent(&self) -> bool {
        self.lstm.is_some()
    }

    /// `ppo-lstm` acting (docs/comparison-algorithms.md, "Recurrent acting and state0"): for each of the B
    /// observations, advances that
    /// env's state (`state_dim` floats, `[h_pi, c_pi, h_vf, c_vf]` or `[h_pi, c_pi]`) through the
    /// actor LSTM and the critic, then fills `out` as [`InferenceNet::act_step`] does (one option) from the
    /// LSTM outputs. Resetting a state at an episode start is the caller's.
    pub fn act_recurrent(&self, obs: &[f32], state: &mut [f32], out: &mut ActOut) -> Result<(), ModelError> {
        let (lstm, batch) = self.recurrent_io(obs, state.len())?;
        let (per, d, hid) = (
            self.spec.action_params(),
            self.spec.state_dim(),
            self.spec.lstm_hidden_size,
        );
        out.batch = batch;
        out.dist.resize(batch * per, 0.0);
        out.values.resize(batch, 0.0);
        out.log_std.clone_from(&self.log_std);
        out.transition_trunk.clear();
        let raw = self.spec.raw_obs_dim();
        let mut guard = self.scratch.get();
        let s = &mut *guard;
        self.batch_features(obs, batch, s)?;
        for b in 0..batch {
            self.features(b, &obs[b * raw..(b + 1) * raw], &s.batch_feat, &mut s.feat);
            let st = &mut state[b * d..(b + 1) * d];
            lstm.step_actor(&s.feat, st, &mut s.gates);
            self.policy
                .forward_sample(&self.params, &st[..hid], &mut s.tmp, &mut s.hidden);
            let dist = &mut out.dist[b * per..(b + 1) * per];
            self.action_head.forward_sample(&self.params, &s.hidden, dist);
            if let ActionKind::Discrete(_) = self.spec.action_kind() {
                log_softmax_in_place(dist);
            }
            lstm.step_critic(&self.params, &s.feat, st, &mut s.gates, &mut s.critic_latent);
            self.value
                .forward_sample(&self.params, &s.critic_latent, &mut s.tmp, &mut s.hidden);
            self.value_head
                .forward_sample(&self.params, &s.hidden, &mut out.values[b..b + 1]);
        }
        Ok(())
    }

    /// V of each observation through the critic LSTM stepped from a copy of its env's state,
    /// which stays as it is: the bootstrap value of a final or a next observation (sb3-contrib
    /// `predict_values` with the current LSTM states).
    pub fn values_recurrent(&self, obs: &[f32], state: &[f32], values: &mut [f32]) -> Result<(), ModelError> {
        let (lstm, batch) = self.recurrent_io(obs, state.len())?;
        if values.len() != batch {
            return Err(ModelError::InputLen {
                what: "values (one per observation)",
                got: values.len(),
                per_sample: 1,
            });
        }
        let (raw, d) = (self.spec.raw_obs_dim(), self.spec.state_dim());
        let mut guard = self.scratch.get();
        let s = &mut *guard;
        self.batch_features(obs, batch, s)?;
        for b in 0..batch {
            self.features(b, &obs[b * raw..(b + 1) * raw], &s.batch_feat, &mut s.feat);
            s.state.clear();
            s.state.extend_from_slice(&state[b * d..(b + 1) * d]);
            lstm.step_critic(&self.params, &s.feat, &mut s.state, &mut s.gates, &mut s.critic_latent);
            self.value
                .forward_sample(&self.params, &s.critic_latent, &mut s.tmp, &mut s.hidden);
            self.value_head
                .forward_sample(&self.params, &s.hidden, &mut values[b..b + 1]);
        }
        Ok(())
    }

    /// The LSTMs and the batch size, after checking the observation and state lengths.
    fn recurrent_io(&self, obs: &[f32], state_len: usize) -> Result<(&LstmPairF32, usize), ModelError> {
        let lstm = self
            .lstm
            .as_ref()
            .ok_or_else(|| ModelError::InvalidSpec("not a recurrent net (no LSTM)".into()))?;
        let batch = samples(obs.len(), self.spec.raw_obs_dim(), "observations")?;
        if state_len != batch * self.spec.state_dim() {
            return Err(ModelError::InputLen {
                what: "recurrent state (one per observation)",
                got: state_len,
                per_sample: self.spec.state_dim(),
            });
        }
        Ok((lstm, batch))
    }

    /// Per-option action distributions and option values for raw observations (B × raw_dim).
    pub fn act_step(&self, obs: &[f32], out: &mut ActOut) -> Result<(), ModelError> {
        if self.lstm.is_some() {
            return Err(ModelError::InvalidSpec(
                "a recurrent net acts with act_recurrent (it needs the LSTM state)".into(),
            ));
        }
        let raw = self.spec.raw_obs_dim();
        let batch = samples(obs.len(), raw, "observations")?;
        let n = self.spec.n_options;
        let per = self.spec.action_params();
        let hid = self.spec.transition_out();
        out.batch = batch;
        out.dist.resize(batch * n * per, 0.0);
        out.values.resize(batch * n, 0.0);
        out.log_std.clone_from(&self.log_std);
        out.transition_trunk
            .resize(if self.transition.is_some() { batch * hid } else { 0 }, 0.0);
        let beta_width = self.spec.option_critic.map_or(0, |t| t.width(n));
        out.omega
            .resize(if self.option_critic.is_some() { batch * n } else { 0 }, 0.0);
        out.beta.resize(batch * beta_width, 0.0);
        let mut guard = self.scratch.get();
        let s = &mut *guard;
        self.batch_features(obs, batch, s)?;
        for b in 0..batch {
            self.features(b, &obs[b * raw..(b + 1) * raw], &s.batch_feat, &mut s.feat);
            self.policy
                .forward_sample(&self.params, &s.feat, &mut s.tmp, &mut s.hidden);
            let dist = &mut out.dist[b * n * per..(b + 1) * n * per];
            self.action_head.forward_sample(&self.params, &s.hidden, dist);
            if let ActionKind::Discrete(_) = self.spec.action_kind() {
                dist.chunks_exact_mut(per).for_each(log_softmax_in_place);
            }
            self.value
                .forward_sample(&self.params, &s.feat, &mut s.tmp, &mut s.hidden);
            self.value_head
                .forward_sample(&self.params, &s.hidden, &mut out.values[b * n..(b + 1) * n]);
            if let Some(tr) = &self.transition {
                tr.trunk
                    .forward_sample(&self.params, &s.feat, &mut s.tmp, &mut s.hidden);
                out.transition_trunk[b * hid..(b + 1) * hid].copy_from_slice(&s.hidden);
            }
            if let Some(oc) = &self.option_critic {
                oc.forward(
                    &self.params,
                    &s.feat,
                    &mut s.tmp,
                    &mut s.hidden,
                    &mut out.omega[b * n..(b + 1) * n],
                    &mut out.beta[b * beta_width..(b + 1) * beta_width],
                );
            }
        }
        Ok(())
    }

    /// π_ψ(z' | s, a, z) (B × n × n) for raw observations (B × raw_obs) and raw actions
    /// (B × raw_action, a discrete action as its index); the identity without a transition model.
    pub fn transition_step(&self, obs: &[f32], actions: &[f32], out: &mut [f32]) -> Result<(), ModelError> {
        let raw = self.spec.raw_obs_dim();
        let batch = samples(obs.len(), raw, "observations")?;
        self.check_transition_io(batch, actions, out)?;
        let Some(tr) = &self.transition else {
            identity(self.spec.n_options, out);
            return Ok(());
        };
        let mut guard = self.scratch.get();
        let s = &mut *guard;
        let (ra, nn) = (self.spec.raw_action_dim(), self.spec.n_options * self.spec.n_options);
        self.batch_features(obs, batch, s)?;
        let mut trunk_out = std::mem::take(&mut s.hidden);
        for b in 0..batch {
            self.features(b, &obs[b * raw..(b + 1) * raw], &s.batch_feat, &mut s.feat);
            tr.trunk
                .forward_sample(&self.params, &s.feat, &mut s.tmp, &mut trunk_out);
            self.transition_head(
                tr,
                &trunk_out,
                &actions[b * ra..(b + 1) * ra],
                s,
                &mut out[b * nn..(b + 1) * nn],
            );
        }
        s.hidden = trunk_out;
        Ok(())
    }

    /// As [`InferenceNet::transition_step`] for the observations of the last `act_step` call,
    /// reusing its transition-trunk output (the actor's usual order: act, then update ζ).
    pub fn transition_after_act(&self, act: &ActOut, actions: &[f32], out: &mut [f32]) -> Result<(), ModelError> {
        let batch = act.batch;
        self.check_transition_io(batch, actions, out)?;
        let Some(tr) = &self.transition else {
            identity(self.spec.n_options, out);
            return Ok(());
        };
        let hid = self.spec.transition_out();
        let mut guard = self.scratch.get();
        let (ra, nn) = (self.spec.raw_action_dim(), self.spec.n_options * self.spec.n_options);
        for b in 0..batch {
            let trunk_out = &act.transition_trunk[b * hid..(b + 1) * hid];
            self.transition_head(
                tr,
                trunk_out,
                &actions[b * ra..(b + 1) * ra],
                &mut guard,
                &mut out[b * nn..(b + 1) * nn],
            );
        }
        Ok(())
    }

    fn check_transition_io(&self, batch: usize, actions: &[f32], out: &[f32]) -> Result<(), ModelError> {
        let ra = self.spec.raw_action_dim();
        let nn = self.spec.n_options * self.spec.n_options;
        if actions.len() != batch * ra {
            return Err(ModelError::InputLen {
                what: "actions (one per observation)",
                got: actions.len(),
                per_sample: ra,
            });
        }
        if out.len() != batch * nn {
            return Err(ModelError::InputLen {
                what: "transition output (one n×n block per observation)",
                got: out.len(),
                per_sample: nn,
            });
        }
        Ok(())
    }

    /// One sample's π_ψ from its transition-trunk output and raw action.
    fn transition_head(
        &self,
        tr: &TransitionHead,
        trunk_out: &[f32],
        action: &[f32],
        s: &mut Scratch,
        out: &mut [f32],
    ) {
        let n = self.spec.n_options;
        s.x.clear();
        s.x.extend_from_slice(trunk_out);
        match self.spec.action_kind() {
            ActionKind::Discrete(k) => {
                let start = s.x.len();
                s.x.resize(start + k, 0.0);
                let idx = action[0] as u32 as usize;
                if idx < k {
                    s.x[start + idx] = 1.0;
                }
            }
            ActionKind::Continuous(_) => s.x.extend_from_slice(action),
        }
        for (k, layer) in tr.mixer.iter().enumerate() {
            s.xh.clear();
            s.xh.extend_from_slice(&s.x);
            if k > 0 {
                s.xh.extend_from_slice(&s.h);
            }
            s.h.resize(layer.out, 0.0);
            layer.forward_sample(&self.params, &s.xh, &mut s.h);
            self.spec.activation.apply_f32(&mut s.h);
        }
        s.xh.clear();
        s.xh.extend_from_slice(&s.x);
        s.xh.extend_from_slice(&s.h);
        s.logits.resize(n * n, 0.0);
        tr.logits.forward_sample(&self.params, &s.xh, &mut s.logits);
        s.gate.resize(1, 0.0);
        tr.gate.forward_sample(&self.params, &s.xh, &mut s.gate);
        let gate = 1.0 / (1.0 + (-(s.gate[0] + self.spec.switch_bias as f32)).exp());
        let (keep, floor) = ((1.0 - PSI_SMOOTHING) as f32, (PSI_SMOOTHING / n as f64) as f32);
        for (z, (row, logit_row)) in out.chunks_exact_mut(n).zip(s.logits.chunks_exact(n)).enumerate() {
            let max = logit_row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let sum: f32 = logit_row.iter().map(|l| (l - max).exp()).sum();
            for (zp, (p, l)) in row.iter_mut().zip(logit_row).enumerate() {
                let stay = if zp == z { 1.0 - gate } else { 0.0 };
                *p = keep * (stay + gate * (l - max).exp() / sum) + floor;
            }
        }
    }

    /// Runs the NatureCNN over the whole batch into `s.batch_feat` (nothing for flattened
    /// observations).
    fn batch_features(&self, obs: &[f32], batch: usize, s: &mut Scratch) -> Result<(), ModelError> {
        if let Some(cnn) = &self.cnn {
            cnn.features(obs, batch, &mut s.batch_feat);
        }
        Ok(())
    }

    /// Features of sample `b`, whose raw observation is `raw`: its row of `batch_feat` after a
    /// NatureCNN, else one-hot for discrete (zero row if out of range) or the raw values.
    fn features(&self, b: usize, raw: &[f32], batch_feat: &[f32], feat: &mut Vec<f32>) {
        if self.cnn.is_some() {
            let width = self.spec.feature_dim();
            feat.clear();
            feat.extend_from_slice(&batch_feat[b * width..(b + 1) * width]);
            return;
        }
        match &self.spec.obs_space {
            Space::Discrete(k) => {
                feat.clear();
                feat.resize(*k, 0.0);
                let idx = raw[0] as u32 as usize;
                if idx < *k {
                    feat[idx] = 1.0;
                }
            }
            Space::Box { .. } => {
                feat.clear();
                feat.extend_from_slice(raw);
            }
        }
    }
}

/// Number of samples in a flat buffer of `len` values, `per` per sample.
fn samples(len: usize, per: usize, what: &'static str) -> Result<usize, ModelError> {
    if len.checked_rem(per) != Some(0) {
        return Err(ModelError::InputLen {
            what,
            got: len,
            per_sample: per,
        });
    }
    Ok(len / per)
}

/// Fills consecutive n×n blocks with the identity.
fn identity(n: usize, out: &mut [f32]) {
    for (i, v) in out.iter_mut().enumerate() {
        let (z, zp) = ((i / n) % n, i % n);
        *v = if z == zp { 1.0 } else { 0.0 };
    }
}
/// `x ← x − logsumexp(x)`.
fn log_softmax_in_place(x: &mut [f32]) {
    let max = x.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let lse = max + x.iter().map(|v| (v - max).exp()).sum::<f32>().ln();
    x.iter_mut().for_each(|v| *v -= lse);
}
