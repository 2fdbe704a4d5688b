//! A minibatch as flat row-major f32 buffers: what the fast path reads, and what the candle
//! [`Minibatch`] is built from, so both paths see the same gathered samples.
//!
//! The fields mean what they mean in [`Minibatch`] (ARCHITECTURE.md, "Losses"): behaviour quantities
//! and targets are constants of the update; only the current parameters are re-evaluated.

use candle_core::{Device, Tensor};

use crate::algo::PrevOption;
use crate::config::Algo;
use crate::loss::{LossError, Minibatch};
use crate::option_math::Targets;
use crate::trajectory::Rollout;
use soap_envs::Space;

/// B samples; widths are per sample (n options, raw observation and action widths).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FlatBatch {
    /// Samples B.
    pub len: usize,
    /// Raw observations (B × raw_obs; a discrete observation is its index).
    pub obs: Vec<f32>,
    /// Raw actions (B × raw_action; a discrete action is its index).
    pub actions: Vec<f32>,
    /// ζ_t (B × n).
    pub zeta: Vec<f32>,
    /// α_t (B).
    pub alpha: Vec<f32>,
    /// log π_old(a_t | s_t, z) (B × n).
    pub log_pi_old: Vec<f32>,
    /// π_ψ_old(z' | s_t, a_t, z) (B × n × n).
    pub psi_old: Vec<f32>,
    /// R_t[z] (B × n).
    pub returns: Vec<f32>,
    /// V_old(s_t, z) (B × n).
    pub values_old: Vec<f32>,
    /// SOAP G (B × n), PPOEM Q (B × n × n) or PPO A (B).
    pub adv: Vec<f32>,
    /// PPOEM J (B × n × n); empty otherwise.
    pub joint: Vec<f32>,
    /// PPOC's (the authors' form) and DAC's z_{t−1} one-hot, zeros at an episode start (B × n);
    /// empty otherwise.
    pub prev_option: Vec<f32>,
}

impl FlatBatch {
    /// Gathers the samples `idx` of `rollout` and its `targets` for `algo`, reusing the buffers.
    pub fn gather(&mut self, algo: Algo, rollout: &Rollout, targets: &Targets<f32>, idx: &[usize]) {
        let s = rollout.shape;
        let n = s.n_options;
        let rule = crate::algo::of(algo);
        self.len = idx.len();
        take_rows(&mut self.obs, &rollout.obs, s.obs_dim, idx);
        take_rows(&mut self.actions, &rollout.actions, s.act_dim, idx);
        take_rows(&mut self.zeta, &rollout.zeta, n, idx);
        take_rows(&mut self.alpha, &targets.alpha, 1, idx);
        take_rows(&mut self.log_pi_old, &rollout.log_pi, n, idx);
        take_rows(&mut self.psi_old, &rollout.psi, n * n, idx);
        take_rows(&mut self.values_old, &rollout.value, n, idx);
        rule.gather_targets(targets, idx, n, &mut self.adv, &mut self.returns);
        if rule.gathers_joint() {
            take_rows(&mut self.joint, &targets.joint, n * n, idx);
        } else {
            self.joint.clear();
        }
        let prev = match rule.prev_option() {
            PrevOption::Never => false,
            PrevOption::IfRecorded => !targets.prev_option.is_empty(),
            PrevOption::Always => true,
        };
        if prev {
            take_rows(&mut self.prev_option, &targets.prev_option, n, idx);
        } else {
            self.prev_option.clear();
        }
    }

    /// The same samples as candle tensors on `dev`, the model's device (actions as u32 indices
    /// when `action_space` is discrete).
    pub fn to_minibatch(
        &self,
        algo: Algo,
        action_space: &Space,
        n: usize,
        dev: &Device,
    ) -> candle_core::Result<Minibatch> {
        let b = self.len;
        let rule = crate::algo::of(algo);
        let t = |v: &[f32], shape: &[usize]| Tensor::from_slice(v, shape, dev);
        let actions = match action_space {
            Space::Discrete(_) => Tensor::from_vec(self.actions.iter().map(|&a| a as u32).collect::<Vec<_>>(), b, dev)?,
            Space::Box { low, .. } => t(&self.actions, &[b, low.len()])?,
        };
        Ok(Minibatch {
            obs: t(&self.obs, &[b, self.obs.len() / b.max(1)])?,
            actions,
            zeta: t(&self.zeta, &[b, n])?,
            alpha: t(&self.alpha, &[b])?,
            log_pi_old: t(&self.log_pi_old, &[b, n])?,
            psi_old: t(&self.psi_old, &[b, n, n])?,
            returns: t(&self.returns, &[b, rule.returns_width(n)])?,
            values_old: t(&self.values_old, &[b, n])?,
            adv: t(&self.adv, &[&[b][..], &rule.adv_shape(n)].concat())?,
            joint: if rule.gathers_joint() {
                Some(t(&self.joint, &[b, n, n])?)
            } else {
                None
            },
            prev_option: match rule.prev_option() {
                PrevOption::Always => Some(t(&self.prev_option, &[b, n])?),
                PrevOption::IfRecorded if !self.prev_option.is_empty() => Some(t(&self.prev_option, &[b, n])?),
                _ => None,
            },
        })
    }

    /// The buffers of a candle [`Minibatch`] (tests and benches: batches built as tensors).
    pub fn from_minibatch(mb: &Minibatch) -> Result<Self, LossError> {
        let v = |t: &Tensor| -> Result<Vec<f32>, LossError> {
            Ok(t.to_dtype(candle_core::DType::F32)?.flatten_all()?.to_vec1::<f32>()?)
        };
        Ok(Self {
            len: mb.len()?,
            obs: v(&mb.obs)?,
            actions: v(&mb.actions)?,
            zeta: v(&mb.zeta)?,
            alpha: v(&mb.alpha)?,
            log_pi_old: v(&mb.log_pi_old)?,
            psi_old: v(&mb.psi_old)?,
            returns: v(&mb.returns)?,
            values_old: v(&mb.values_old)?,
            adv: v(&mb.adv)?,
            joint: mb.joint.as_ref().map(v).transpose()?.unwrap_or_default(),
            prev_option: mb.prev_option.as_ref().map(v).transpose()?.unwrap_or_default(),
        })
    }
}

/// Replaces `dst` with the `width`-wide rows `idx` of the row-major `src`.
pub(crate) fn take_rows(dst: &mut Vec<f32>, src: &[f32], width: usize, idx: &[usize]) {
    dst.clear();
    for &i in idx {
        dst.extend_from_slice(&src[i * width..(i + 1) * width]);
    }
}
