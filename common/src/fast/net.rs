//! The option policy of [`crate::model::OptionPolicy`] (ARCHITECTURE.md, "The option policy network") as a hand-written
//! forward and backward over one flat parameter buffer: the same layers, read by checkpoint key,
//! for any trunk depth and width, so the candle model stays the definition and the reference.
//!
//! Forward keeps every layer's output in a [`Workspace`] that is reused across minibatches;
//! backward takes the loss's gradients with respect to the network outputs (joint p, log π,
//! entropy, values; [`super::loss`]) and writes every parameter gradient once.

use super::FastError;
use crate::layers::minibatch::act_backward;
use crate::layers::{Band, BandMut, Cnn, CnnWork, Conv, Linear, Trunk};
use crate::model::layout::{LinearLayer, NetLayers, NetLayout, LOG_STD, TRANSITION};
use crate::model::nature_cnn::{CnnLayout, ConvLayer};
use crate::model::transition::PSI_SMOOTHING;
use crate::model::Activation;
use crate::model::{ActionKind, Features, ModelError, PolicySpec};
use crate::optim::FlatParams;
use soap_envs::Space;

/// ½·ln(2π), the Gaussian normaliser per action dimension (as in the candle model).
const HALF_LN_2PI: f32 = 0.918_938_5;

/// The place of `name` in `params`, checked against `shape`.
fn offset(params: &FlatParams, name: &str, shape: &[usize]) -> Result<usize, ModelError> {
    let (range, dims) = params
        .find(name)
        .ok_or_else(|| ModelError::MissingParam(name.to_string()))?;
    if dims != shape {
        return Err(ModelError::ParamShape {
            name: name.to_string(),
            expected: shape.to_vec(),
            got: dims.to_vec(),
        });
    }
    Ok(range.start)
}

/// The place of `layer`'s weight and bias in `params`.
fn linear(params: &FlatParams, layer: &LinearLayer) -> Result<Linear, ModelError> {
    let (inp, out) = (layer.inp, layer.out);
    Ok(Linear::at(
        layer,
        offset(params, &layer.weight(), &[out, inp])?,
        offset(params, &layer.bias(), &[out])?,
    ))
}

/// The place of `layer`'s kernel and bias in `params`.
fn conv(params: &FlatParams, layer: &ConvLayer) -> Result<Conv, ModelError> {
    let (out, pl) = (layer.geometry.out_channels, layer.geometry.patch_len());
    Ok(Conv::at(
        layer,
        offset(params, &layer.weight(), &[out, pl])?,
        offset(params, &layer.bias(), &[out])?,
    ))
}

/// The policy or the value branch of the network (a trunk and its head).
#[derive(Clone, Copy)]
enum Branch {
    Policy,
    Value,
}

/// π_ψ's layers after its trunk.
#[derive(Clone, Debug)]
struct TransitionPlan {
    trunk: Trunk,
    mixer: Vec<Linear>,
    act: Activation,
    logits: Linear,
    gate: Linear,
    /// Width of `x = [trunk(s), embed(a)]`.
    x_dim: usize,
    /// Width of each mixer layer.
    width: usize,
    /// The gate's logit offset b_g (`options.switch_bias`).
    switch_bias: f32,
}

/// Where each layer of a [`PolicySpec`]'s network lies in a [`FlatParams`] buffer.
#[derive(Clone, Debug)]
pub struct NetPlan {
    n: usize,
    kind: ActionKind,
    obs_space: Space,
    raw_obs: usize,
    feat: usize,
    /// The image features extractor (CnnPolicy).
    cnn: Option<Cnn>,
    policy: Trunk,
    action_head: Linear,
    log_std: Option<usize>,
    value: Trunk,
    value_head: Linear,
    transition: Option<TransitionPlan>,
}

/// Forward results and backward scratch of one slice of a minibatch, reused between calls.
#[derive(Debug, Default)]
pub struct Workspace {
    rows: usize,
    feats: Vec<f32>,
    /// The NatureCNN's outputs and scratch.
    cnn: CnnWork,
    /// dL/d(features), summed over every trunk (NatureCNN only).
    dfeats: Vec<f32>,
    pi_h: Vec<Vec<f32>>,
    vf_h: Vec<Vec<f32>>,
    tr_h: Vec<Vec<f32>>,
    /// Discrete: log-softmax per option (rows × n × |A|); continuous: means (rows × n × dim).
    head: Vec<f32>,
    /// Discrete: the action indices (rows).
    action_idx: Vec<usize>,
    /// Continuous: `(a − μ)/σ` (rows × n × dim).
    std_actions: Vec<f32>,
    /// The mixer input `x = [trunk(s), embed(a)]` (rows × x_dim).
    x0: Vec<f32>,
    /// `[x | h_k]` per mixer layer (rows × (x_dim + width)).
    mix: Vec<Vec<f32>>,
    /// softmax_{z'} of the transition logits (rows × n × n).
    switch: Vec<f32>,
    /// Switch gate g (rows).
    gate: Vec<f32>,
    /// π_ψ (rows × n × n).
    pub(crate) psi: Vec<f32>,
    /// Joint p = π_θ(a|s,z)·π_ψ(z'|s,a,z) (rows × n × n).
    pub(crate) p: Vec<f32>,
    /// log π_θ(a | s, z) (rows × n).
    pub(crate) log_pi: Vec<f32>,
    /// H(π_θ(·|s,z)) (rows × n).
    pub(crate) entropy: Vec<f32>,
    /// V(s, z) (rows × n).
    pub(crate) values: Vec<f32>,
    /// dL/dp (rows × n × n), filled by the loss when the joint is used.
    pub(crate) dp: Vec<f32>,
    /// dL/dlog π directly (PPO), rows × n.
    pub(crate) dlog_pi: Vec<f32>,
    /// dL/dH (rows × n).
    pub(crate) dentropy: Vec<f32>,
    /// dL/dV (rows × n).
    pub(crate) dvalues: Vec<f32>,
    d1: Vec<f32>,
    d2: Vec<f32>,
    dx: Vec<f32>,
}

impl NetPlan {
    /// The layers of `spec` found in `params` by checkpoint key; a missing or misshapen
    /// parameter is an error.
    pub fn new(spec: &PolicySpec, params: &FlatParams) -> Result<Self, ModelError> {
        spec.validate()?;
        let n = spec.n_options;
        let feat = spec.feature_dim();
        let layout = NetLayout::of(spec);
        let log_std = match layout.log_std {
            None => None,
            Some(shape) => Some(offset(params, LOG_STD, &shape)?),
        };
        let NetLayers {
            policy,
            action_head,
            value,
            value_head,
            transition,
        } = layout.build(|t| Trunk::build(t, |l| linear(params, l)), |l| linear(params, l))?;
        let cnn = match spec.features {
            Features::Flatten => None,
            Features::NatureCnn { shape } => {
                let layout = CnnLayout::nature(shape).map_err(ModelError::InvalidSpec)?;
                Some(Cnn::build(&layout, |c| conv(params, c), |l| linear(params, l))?)
            }
        };
        let transition = transition
            .zip(layout.transition.as_ref())
            .map(|(t, desc)| TransitionPlan {
                trunk: t.trunk,
                mixer: t.mixer,
                act: desc.activation,
                logits: t.logits,
                gate: t.gate,
                x_dim: desc.x_dim,
                width: spec.transition_width,
                switch_bias: spec.switch_bias as f32,
            });
        Ok(Self {
            n,
            kind: spec.action_kind(),
            obs_space: spec.obs_space.clone(),
            raw_obs: spec.raw_obs_dim(),
            feat,
            cnn,
            policy,
            action_head,
            log_std,
            value,
            value_head,
            transition,
        })
    }

    /// Number of options n.
    pub fn n_options(&self) -> usize {
        self.n
    }

    /// Multiply-adds per sample of the forward pass (`with_transition`: including π_ψ).
    pub fn macs_per_sample(&self, with_transition: bool) -> usize {
        let heads = self.action_head.macs() + self.value_head.macs();
        let tr = match (&self.transition, with_transition) {
            (Some(t), true) => {
                t.trunk.macs() + t.mixer.iter().map(Linear::macs).sum::<usize>() + t.logits.macs() + t.gate.macs()
            }
            _ => 0,
        };
        let cnn = self.cnn.as_ref().map_or(0, Cnn::macs);
        cnn + self.policy.macs() + self.value.macs() + heads + tr
    }

    /// Whether the spec has a transition model.
    pub fn has_transition(&self) -> bool {
        self.transition.is_some()
    }

    /// The parameter ranges a loss that uses π_ψ (`with_transition`) has gradients for: all of
    /// them, or all but the transition model's (PPO on a model that has one).
    pub fn grad_ranges(&self, params: &FlatParams, with_transition: bool) -> Vec<std::ops::Range<usize>> {
        params
            .entries()
            .filter(|(name, _)| with_transition || !name.starts_with(&format!("{TRANSITION}.")))
            .map(|(_, r)| r)
            .collect()
    }

    /// Evaluates the network on `rows` raw observations and actions: log π_θ, entropies and
    /// values, and with `with_transition` also π_ψ and the joint p.
    pub fn forward(
        &self,
        params: &[f32],
        ws: &mut Workspace,
        obs: &[f32],
        actions: &[f32],
        with_transition: bool,
    ) -> Result<(), FastError> {
        let rows = obs.len() / self.raw_obs;
        let n = self.n;
        ws.rows = rows;
        match &self.cnn {
            Some(cnn) => cnn.forward(params, obs, rows, &mut ws.cnn, &mut ws.feats),
            None => self.features(obs, rows, &mut ws.feats),
        }
        self.policy.forward(params, &ws.feats, rows, &mut ws.pi_h);
        let head = &self.action_head;
        ws.head.resize(rows * head.out, 0.0);
        let y = BandMut::new(&mut ws.head, head.out);
        head.forward(
            params,
            Band::new(trunk_out(&ws.pi_h, &ws.feats), head.inp),
            y,
            rows,
            None,
        );
        ws.log_pi.resize(rows * n, 0.0);
        ws.entropy.resize(rows * n, 0.0);
        match self.kind {
            ActionKind::Discrete(k) => {
                ws.action_idx.clear();
                for &a in &actions[..rows] {
                    ws.action_idx.push(action_index(a, k)?);
                }
                for (b, logits) in ws.head.chunks_exact_mut(n * k).enumerate() {
                    let a = ws.action_idx[b];
                    for (z, row) in logits.chunks_exact_mut(k).enumerate() {
                        log_softmax(row);
                        ws.log_pi[b * n + z] = row[a];
                        ws.entropy[b * n + z] = -row.iter().map(|l| l.exp() * l).sum::<f32>();
                    }
                }
            }
            ActionKind::Continuous(dim) => {
                let log_std = &params[self.log_std.expect("continuous plan has log_std")..][..n * dim];
                ws.std_actions.resize(rows * n * dim, 0.0);
                for b in 0..rows {
                    let a = &actions[b * dim..(b + 1) * dim];
                    for z in 0..n {
                        let i = (b * n + z) * dim;
                        let ls = &log_std[z * dim..(z + 1) * dim];
                        let mut lp = 0.0f32;
                        let mut ent = 0.0f32;
                        for d in 0..dim {
                            let s = (a[d] - ws.head[i + d]) / ls[d].exp();
                            ws.std_actions[i + d] = s;
                            lp += (-0.5 * (s * s) - HALF_LN_2PI) - ls[d];
                            ent += ls[d] + (0.5 + HALF_LN_2PI);
                        }
                        ws.log_pi[b * n + z] = lp;
                        ws.entropy[b * n + z] = ent;
                    }
                }
            }
        }
        self.value.forward(params, &ws.feats, rows, &mut ws.vf_h);
        let vh = &self.value_head;
        ws.values.resize(rows * n, 0.0);
        let y = BandMut::new(&mut ws.values, vh.out);
        vh.forward(params, Band::new(trunk_out(&ws.vf_h, &ws.feats), vh.inp), y, rows, None);
        ws.psi.resize(rows * n * n, 0.0);
        ws.p.resize(rows * n * n, 0.0);
        match (&self.transition, with_transition) {
            (Some(tr), true) => self.transition_forward(tr, params, ws, actions)?,
            (None, true) => ws.psi.iter_mut().enumerate().for_each(|(i, v)| {
                *v = if (i / n) % n == i % n { 1.0 } else { 0.0 };
            }),
            (_, false) => return Ok(()),
        }
        for (b_z, (p, psi)) in ws.p.chunks_exact_mut(n).zip(ws.psi.chunks_exact(n)).enumerate() {
            let pi = ws.log_pi[b_z].exp();
            p.iter_mut().zip(psi).for_each(|(p, s)| *p = s * pi);
        }
        Ok(())
    }

    fn transition_forward(
        &self,
        tr: &TransitionPlan,
        params: &[f32],
        ws: &mut Workspace,
        actions: &[f32],
    ) -> Result<(), FastError> {
        let (rows, n) = (ws.rows, self.n);
        let (x_dim, width) = (tr.x_dim, tr.width);
        let xw = x_dim + width;
        tr.trunk.forward(params, &ws.feats, rows, &mut ws.tr_h);
        let hid = tr.trunk.out();
        let trunk_out = trunk_out(&ws.tr_h, &ws.feats);
        ws.x0.resize(rows * x_dim, 0.0);
        for (b, row) in ws.x0.chunks_exact_mut(x_dim).enumerate() {
            row[..hid].copy_from_slice(&trunk_out[b * hid..(b + 1) * hid]);
            let embed = &mut row[hid..];
            match self.kind {
                ActionKind::Discrete(_) => {
                    embed.fill(0.0);
                    embed[ws.action_idx[b]] = 1.0;
                }
                ActionKind::Continuous(dim) => embed.copy_from_slice(&actions[b * dim..(b + 1) * dim]),
            }
        }
        ws.mix.resize_with(tr.mixer.len(), Vec::new);
        for buf in ws.mix.iter_mut() {
            buf.resize(rows * xw, 0.0);
            for (row, x) in buf.chunks_exact_mut(xw).zip(ws.x0.chunks_exact(x_dim)) {
                row[..x_dim].copy_from_slice(x);
            }
        }
        for (k, layer) in tr.mixer.iter().enumerate() {
            let (done, rest) = ws.mix.split_at_mut(k);
            let out = &mut rest[0][x_dim..];
            let (input, stride): (&[f32], usize) = if k == 0 { (&ws.x0, x_dim) } else { (&done[k - 1], xw) };
            layer.forward(
                params,
                Band::new(input, stride),
                BandMut::new(out, xw),
                rows,
                Some(tr.act),
            );
        }
        let m = last(&ws.mix);
        ws.switch.resize(rows * n * n, 0.0);
        let switch = BandMut::new(&mut ws.switch, n * n);
        tr.logits.forward(params, Band::new(m, xw), switch, rows, None);
        ws.gate.resize(rows, 0.0);
        let gate = BandMut::new(&mut ws.gate, 1);
        tr.gate.forward(params, Band::new(m, xw), gate, rows, None);
        let (keep, floor) = ((1.0 - PSI_SMOOTHING) as f32, (PSI_SMOOTHING / n as f64) as f32);
        for b in 0..rows {
            let g = 1.0 / ((-(ws.gate[b] + tr.switch_bias)).exp() + 1.0);
            ws.gate[b] = g;
            for z in 0..n {
                let i = (b * n + z) * n;
                softmax(&mut ws.switch[i..i + n]);
                for zp in 0..n {
                    let eye = if z == zp { 1.0 } else { 0.0 };
                    ws.psi[i + zp] = (eye * (1.0 - g) + ws.switch[i + zp] * g) * keep + floor;
                }
            }
        }
        Ok(())
    }

    /// Writes into `grads` the gradient of the loss whose output gradients the loss put in `ws`
    /// (`dp` when `with_transition`, plus `dlog_pi`, `dentropy`, `dvalues`); `obs` are the raw
    /// observations of the last [`NetPlan::forward`].
    pub fn backward(&self, params: &[f32], grads: &mut [f32], ws: &mut Workspace, obs: &[f32], with_transition: bool) {
        let (rows, n) = (ws.rows, self.n);
        if with_transition {
            // p = ψ·e with e = exp(log π): de = Σ_z' dp·ψ, dlog π = de·e, dψ = dp·e.
            for (b_z, dp) in ws.dp.chunks_exact_mut(n).enumerate() {
                let e = ws.log_pi[b_z].exp();
                let psi = &ws.psi[b_z * n..(b_z + 1) * n];
                let de: f32 = dp.iter().zip(psi).map(|(d, s)| d * s).sum();
                ws.dlog_pi[b_z] += de * e;
                dp.iter_mut().for_each(|d| *d *= e);
            }
        }
        self.action_backward(params, grads, ws);
        if self.cnn.is_some() {
            ws.dfeats.clear();
            ws.dfeats.resize(rows * self.feat, 0.0);
        }
        self.branch_backward(Branch::Policy, params, grads, ws);
        self.branch_backward(Branch::Value, params, grads, ws);

        if let (Some(tr), true) = (&self.transition, with_transition) {
            self.transition_backward(tr, params, grads, ws);
        }
        if let Some(cnn) = &self.cnn {
            cnn.backward(params, grads, (obs, &ws.feats), rows, &mut ws.cnn, &mut ws.dfeats);
        }
    }

    /// A head and the trunk under it, backward from the head's output gradient (`ws.head` for
    /// the policy, `ws.dvalues` for the values), adding the features' gradient into `ws.dfeats`
    /// behind a NatureCNN.
    fn branch_backward(&self, branch: Branch, params: &[f32], grads: &mut [f32], ws: &mut Workspace) {
        let rows = ws.rows;
        let Workspace {
            feats,
            pi_h,
            vf_h,
            head: logits,
            dvalues,
            d1,
            d2,
            dfeats,
            ..
        } = ws;
        let (trunk, head, hs, dz) = match branch {
            Branch::Policy => (&self.policy, &self.action_head, &*pi_h, &*logits),
            Branch::Value => (&self.value, &self.value_head, &*vf_h, &*dvalues),
        };
        head_backward(head, params, grads, trunk_out(hs, feats), dz, rows, d1);
        let dfeats = self.cnn.is_some().then_some(dfeats.as_mut_slice());
        trunk.backward(params, grads, (feats, hs), rows, (d1, d2), dfeats);
    }

    /// Action distribution: turns `ws.head` into dL/dlogits (discrete) or dL/dμ (continuous)
    /// and writes dL/dlog σ.
    fn action_backward(&self, params: &[f32], grads: &mut [f32], ws: &mut Workspace) {
        let (rows, n) = (ws.rows, self.n);
        match self.kind {
            ActionKind::Discrete(k) => {
                // d log π_a/dx_j = δ_ja − π_j;  dH/dx_j = −π_j (log π_j + H).
                for b_z in 0..rows * n {
                    let row = &mut ws.head[b_z * k..(b_z + 1) * k];
                    let (dlp, dh, h) = (ws.dlog_pi[b_z], ws.dentropy[b_z], ws.entropy[b_z]);
                    let taken = ws.action_idx[b_z / n];
                    for (j, l) in row.iter_mut().enumerate() {
                        let pi = l.exp();
                        let hit = if j == taken { 1.0 } else { 0.0 };
                        *l = dlp * (hit - pi) - dh * pi * (*l + h);
                    }
                }
            }
            ActionKind::Continuous(dim) => {
                let off = self.log_std.expect("continuous plan has log_std");
                let log_std = &params[off..off + n * dim];
                let dls = &mut grads[off..off + n * dim];
                dls.fill(0.0);
                for b_z in 0..rows * n {
                    let z = b_z % n;
                    let (dlp, dh) = (ws.dlog_pi[b_z], ws.dentropy[b_z]);
                    for d in 0..dim {
                        let s = ws.std_actions[b_z * dim + d];
                        // log π = Σ −½s² − log σ − ½ln2π with s = (a − μ)/σ.
                        ws.head[b_z * dim + d] = dlp * s / log_std[z * dim + d].exp();
                        dls[z * dim + d] += dlp * (s * s - 1.0) + dh;
                    }
                }
            }
        }
    }

    fn transition_backward(&self, tr: &TransitionPlan, params: &[f32], grads: &mut [f32], ws: &mut Workspace) {
        let (rows, n) = (ws.rows, self.n);
        let (x_dim, width) = (tr.x_dim, tr.width);
        let xw = x_dim + width;
        let keep = (1.0 - PSI_SMOOTHING) as f32;
        // ψ = keep·((1 − g)·I + g·S) + floor: dS = keep·g·dψ, dg = keep·Σ dψ·(S − I); then the
        // softmax and the sigmoid. `switch` becomes dL/dlogits, `gate` dL/d(gate logit).
        for b in 0..rows {
            let g = ws.gate[b];
            let mut dg = 0.0f32;
            for z in 0..n {
                let i = (b * n + z) * n;
                let (dpsi, s) = (&ws.dp[i..i + n], &mut ws.switch[i..i + n]);
                let mut dot = 0.0f32;
                for zp in 0..n {
                    let eye = if z == zp { 1.0 } else { 0.0 };
                    dg += keep * dpsi[zp] * (s[zp] - eye);
                    dot += s[zp] * (keep * g * dpsi[zp]);
                }
                for zp in 0..n {
                    s[zp] *= keep * g * dpsi[zp] - dot;
                }
            }
            ws.gate[b] = dg * g * (1.0 - g);
        }
        let m = last(&ws.mix);
        ws.d2.resize(rows * xw, 0.0);
        let dm = BandMut::new(&mut ws.d2, xw);
        tr.logits
            .backward(params, grads, Band::new(m, xw), &ws.switch, rows, Some((dm, false)));
        let dm = BandMut::new(&mut ws.d2, xw);
        tr.gate
            .backward(params, grads, Band::new(m, xw), &ws.gate, rows, Some((dm, true)));
        // d2 = dL/dm = [dx | dh_L].
        ws.dx.resize(rows * x_dim, 0.0);
        ws.d1.resize(rows * width, 0.0);
        for b in 0..rows {
            ws.dx[b * x_dim..(b + 1) * x_dim].copy_from_slice(&ws.d2[b * xw..b * xw + x_dim]);
            ws.d1[b * width..(b + 1) * width].copy_from_slice(&ws.d2[b * xw + x_dim..(b + 1) * xw]);
        }
        for (k, layer) in tr.mixer.iter().enumerate().rev() {
            act_backward(tr.act, &ws.mix[k][x_dim..], xw, &mut ws.d1, width);
            if k == 0 {
                let dx = BandMut::new(&mut ws.dx, x_dim);
                layer.backward(params, grads, Band::new(&ws.x0, x_dim), &ws.d1, rows, Some((dx, true)));
            } else {
                let dm = BandMut::new(&mut ws.d2, xw);
                layer.backward(
                    params,
                    grads,
                    Band::new(&ws.mix[k - 1], xw),
                    &ws.d1,
                    rows,
                    Some((dm, false)),
                );
                for b in 0..rows {
                    let row = &ws.d2[b * xw..(b + 1) * xw];
                    ws.dx[b * x_dim..(b + 1) * x_dim]
                        .iter_mut()
                        .zip(&row[..x_dim])
                        .for_each(|(d, g)| *d += g);
                    ws.d1[b * width..(b + 1) * width].copy_from_slice(&row[x_dim..]);
                }
            }
        }
        // dx = [d trunk | d embed]: the embedding is data.
        let hid = tr.trunk.out();
        ws.d1.resize(rows * hid, 0.0);
        for b in 0..rows {
            ws.d1[b * hid..(b + 1) * hid].copy_from_slice(&ws.dx[b * x_dim..b * x_dim + hid]);
        }
        let want_dfeats = self.cnn.is_some();
        tr.trunk.backward(
            params,
            grads,
            (&ws.feats, &ws.tr_h),
            rows,
            (&mut ws.d1, &mut ws.d2),
            want_dfeats.then_some(ws.dfeats.as_mut_slice()),
        );
    }

    /// Features of raw observations: one-hot for discrete (a zero row when out of range), the
    /// raw vector otherwise.
    fn features(&self, obs: &[f32], rows: usize, feats: &mut Vec<f32>) {
        feats.clear();
        match &self.obs_space {
            Space::Discrete(k) => {
                feats.resize(rows * k, 0.0);
                for (b, o) in obs.iter().enumerate() {
                    let idx = *o as u32 as usize;
                    if idx < *k {
                        feats[b * k + idx] = 1.0;
                    }
                }
            }
            Space::Box { .. } => feats.extend_from_slice(&obs[..rows * self.feat]),
        }
    }
}

/// A head's backward from `dz` = dL/d(head output): its weight gradients, and dL/d(trunk
/// output) into `d_trunk`.
fn head_backward(
    head: &Linear,
    params: &[f32],
    grads: &mut [f32],
    trunk_out: &[f32],
    dz: &[f32],
    rows: usize,
    d_trunk: &mut Vec<f32>,
) {
    d_trunk.resize(rows * head.inp, 0.0);
    let dx = BandMut::new(d_trunk, head.inp);
    head.backward(
        params,
        grads,
        Band::new(trunk_out, head.inp),
        dz,
        rows,
        Some((dx, false)),
    );
}

fn last(hs: &[Vec<f32>]) -> &[f32] {
    hs.last().map_or(&[], |h| h.as_slice())
}

/// A trunk's output: its last layer's, or the features themselves for an empty trunk (SB3's
/// `net_arch=[]`, CnnPolicy's default).
fn trunk_out<'a>(hs: &'a [Vec<f32>], feats: &'a [f32]) -> &'a [f32] {
    hs.last().map_or(feats, |h| h.as_slice())
}

/// A discrete action index, checked.
fn action_index(a: f32, k: usize) -> Result<usize, FastError> {
    let idx = a as u32 as usize;
    if a < 0.0 || idx >= k || a.fract() != 0.0 {
        return Err(FastError::Action { action: a, k });
    }
    Ok(idx)
}

/// `x ← x − logsumexp(x)` (candle's log_softmax: `(x − max) − ln Σ exp(x − max)`).
fn log_softmax(x: &mut [f32]) {
    let max = x.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    x.iter_mut().for_each(|v| *v -= max);
    let lse = x.iter().map(|v| v.exp()).sum::<f32>().ln();
    x.iter_mut().for_each(|v| *v -= lse);
}

/// `x ← softmax(x)` (candle's: `exp(x − max) / Σ exp(x − max)`).
fn softmax(x: &mut [f32]) {
    let max = x.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    x.iter_mut().for_each(|v| *v = (*v - max).exp());
    let sum: f32 = x.iter().sum();
    x.iter_mut().for_each(|v| *v /= sum);
}
