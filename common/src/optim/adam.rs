//! Adam (Kingma & Ba), with torch's update order:
//! `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`,
//! `θ ← θ − (lr / (1−β₁ᵗ)) · m / (√v / √(1−β₂ᵗ) + ε)`.
//!
//! No weight decay (candle's `ParamsAdamW::default()` has 0.01, which is not Adam). There is one
//! Adam for both learner paths: it steps the flat parameter buffer ([`FlatParams`]) with
//! moments laid out like it, and gives its state by parameter name ([`AdamState`]) for
//! checkpoints. The update runs as plain f32 loops, vectorised at run time.

use std::collections::BTreeMap;
use std::ops::Range;

use candle_core::Var;
use candle_nn::VarMap;
use serde::{Deserialize, Serialize};

use super::{FlatParams, OptimError};

/// Adam hyperparameters; defaults are SB3's (lr 3e-4, β 0.9/0.999, ε 1e−5).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    /// Learning rate (may be changed every update by a schedule through [`Adam::set_lr`]).
    pub lr: f64,
    /// First-moment decay β₁.
    pub beta1: f64,
    /// Second-moment decay β₂.
    pub beta2: f64,
    /// Denominator floor ε (SB3 uses 1e−5, torch's default is 1e−8).
    pub eps: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            lr: 3e-4,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-5,
        }
    }
}

/// The optimiser's resumable state: the step count and both moments per parameter name.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AdamState {
    /// Number of steps taken (t in the bias corrections).
    pub step: u64,
    /// First moments by parameter name, flattened row-major.
    pub m: BTreeMap<String, Vec<f32>>,
    /// Second moments by parameter name, flattened row-major.
    pub v: BTreeMap<String, Vec<f32>>,
}

/// Adam over the parameters of a [`FlatParams`] buffer: both moments laid out like it, so the
/// fast path and the candle path step the same state with the same arithmetic.
#[derive(Debug)]
pub struct Adam {
    config: AdamConfig,
    step: u64,
    /// Parameter names and ranges in buffer order (sorted by name).
    entries: Vec<(String, Range<usize>)>,
    /// Per-parameter multiplier of the learning rate (1 unless [`Adam::scale_lr`] set it), in
    /// the order of `entries`. Hyperparameters, not state: a run sets them from its config.
    lr_scales: Vec<f64>,
    m: Vec<f32>,
    v: Vec<f32>,
}

/// The variables of `varmap` sorted by name: the deterministic parameter order that the
/// flat buffer, the optimiser, gradient clipping and checkpoints share (`VarMap::all_vars` is
/// in hash order).
pub fn sorted_vars(varmap: &VarMap) -> Result<Vec<(String, Var)>, OptimError> {
    let data = varmap.data().lock().map_err(|_| OptimError::Poisoned)?;
    let mut vars: Vec<(String, Var)> = data.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(vars)
}

impl Adam {
    /// An optimiser over every parameter of `params`, with zero moments.
    pub fn new(params: &FlatParams, config: AdamConfig) -> Self {
        let entries: Vec<(String, Range<usize>)> = params.entries().map(|(n, r)| (n.to_string(), r)).collect();
        Self {
            config,
            step: 0,
            lr_scales: vec![1.0; entries.len()],
            entries,
            m: vec![0.0; params.len()],
            v: vec![0.0; params.len()],
        }
    }

    /// Multiplies the learning rate of every parameter whose name starts with `prefix` by
    /// `scale` (a parameter group, as in torch's `param_groups`); the schedule still sets the
    /// base rate. Returns how many parameters it applies to, so a caller can tell a prefix that
    /// matches nothing.
    pub fn scale_lr(&mut self, prefix: &str, scale: f64) -> usize {
        let mut matched = 0;
        for ((name, _), s) in self.entries.iter().zip(&mut self.lr_scales) {
            if name.starts_with(prefix) {
                *s = scale;
                matched += 1;
            }
        }
        matched
    }

    /// The learning-rate multipliers, one per parameter in [`Adam::names`] order.
    pub fn lr_scales(&self) -> &[f64] {
        &self.lr_scales
    }

    /// The hyperparameters in use.
    pub fn config(&self) -> AdamConfig {
        self.config
    }

    /// Sets the learning rate for the next steps (learning-rate schedules).
    pub fn set_lr(&mut self, lr: f64) {
        self.config.lr = lr;
    }

    /// The current learning rate.
    pub fn lr(&self) -> f64 {
        self.config.lr
    }

    /// Names of the optimised parameters, sorted.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.entries.iter().map(|(n, _)| n.as_str())
    }

    /// Steps taken (t in the bias corrections).
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// A copy of the resumable state by parameter name, for checkpoints.
    pub fn state(&self) -> AdamState {
        let by_name = |moment: &[f32]| {
            self.entries
                .iter()
                .map(|(n, r)| (n.clone(), moment[r.clone()].to_vec()))
                .collect()
        };
        AdamState {
            step: self.step,
            m: by_name(&self.m),
            v: by_name(&self.v),
        }
    }

    /// Restores a checkpointed state; it must name exactly this optimiser's parameters with
    /// matching sizes and finite values, otherwise nothing is changed.
    pub fn load_state(&mut self, state: AdamState) -> Result<(), OptimError> {
        for (name, r) in &self.entries {
            for (moment, map) in [("m", &state.m), ("v", &state.v)] {
                let got = map
                    .get(name)
                    .ok_or_else(|| OptimError::StateMismatch(format!("no {moment} for {name:?}")))?;
                if got.len() != r.len() {
                    return Err(OptimError::StateMismatch(format!(
                        "{moment} of {name:?} has {} values, the parameter has {}",
                        got.len(),
                        r.len()
                    )));
                }
                if got.iter().any(|x| !x.is_finite()) {
                    return Err(OptimError::StateMismatch(format!("{moment} of {name:?} is not finite")));
                }
            }
        }
        if state.m.len() != self.entries.len() || state.v.len() != self.entries.len() {
            return Err(OptimError::StateMismatch(
                "state names parameters this model does not have".into(),
            ));
        }
        for (name, r) in &self.entries {
            self.m[r.clone()].copy_from_slice(&state.m[name]);
            self.v[r.clone()].copy_from_slice(&state.v[name]);
        }
        self.step = state.step;
        Ok(())
    }

    /// One Adam step on the `active` ranges of `params` with the gradient `grads` (both laid
    /// out as the [`FlatParams`] this optimiser was built for). Parameters outside `active`
    /// have no gradient for this loss and are left untouched, like torch parameters whose
    /// `.grad` is `None`. The update is element-wise, so cutting a range where the learning-rate
    /// multiplier changes leaves every element's arithmetic as it is.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32], active: &[Range<usize>]) {
        self.step += 1;
        let mut group_start = 0;
        while group_start < self.entries.len() {
            let scale = self.lr_scales[group_start];
            let mut group_end = group_start + 1;
            while group_end < self.entries.len() && self.lr_scales[group_end] == scale {
                group_end += 1;
            }
            let group = self.entries[group_start].1.start..self.entries[group_end - 1].1.end;
            let coefs = AdamCoefs::new(&self.config, self.step, scale);
            for r in active {
                let r = r.start.max(group.start)..r.end.min(group.end);
                if r.is_empty() {
                    continue;
                }
                coefs.apply(
                    &mut params[r.clone()],
                    &grads[r.clone()],
                    &mut self.m[r.clone()],
                    &mut self.v[r.clone()],
                );
            }
            group_start = group_end;
        }
    }
}

/// The f32 constants of Adam step `t` (with one learning-rate multiplier).
#[derive(Clone, Copy, Debug)]
pub(crate) struct AdamCoefs {
    step_size: f32,
    bias2_sqrt: f32,
    b1: f32,
    b2: f32,
    one_m_b1: f32,
    one_m_b2: f32,
    eps: f32,
}

impl AdamCoefs {
    /// Constants for step `t` (1-based) of `config`, with the learning rate multiplied by
    /// `lr_scale` (in f64, so a scale of 1 gives exactly the unscaled constants).
    pub(crate) fn new(config: &AdamConfig, t: u64, lr_scale: f64) -> Self {
        let t = t.min(i32::MAX as u64) as i32;
        let AdamConfig { lr, beta1, beta2, eps } = *config;
        // 1 − β in f64 first, as torch does with its Python-float betas.
        Self {
            step_size: (lr * lr_scale / (1.0 - beta1.powi(t))) as f32,
            bias2_sqrt: (1.0 - beta2.powi(t)).sqrt() as f32,
            b1: beta1 as f32,
            b2: beta2 as f32,
            one_m_b1: (1.0 - beta1) as f32,
            one_m_b2: (1.0 - beta2) as f32,
            eps: eps as f32,
        }
    }

    /// One step on parameters `p` with gradients `g` and moments `m`, `v` (equal lengths).
    pub(crate) fn apply(&self, p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]) {
        // The same arithmetic at any SIMD width (no fused multiply-adds): AVX2 when present.
        pulp::Arch::new().dispatch(AdamKernel { c: *self, p, g, m, v })
    }
}

/// [`AdamCoefs::apply`]'s loop as a `pulp` kernel (inlined into a SIMD-feature function).
struct AdamKernel<'a> {
    c: AdamCoefs,
    p: &'a mut [f32],
    g: &'a [f32],
    m: &'a mut [f32],
    v: &'a mut [f32],
}

impl pulp::WithSimd for AdamKernel<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let AdamCoefs {
            step_size,
            bias2_sqrt,
            b1,
            b2,
            one_m_b1,
            one_m_b2,
            eps,
        } = self.c;
        for (((pi, gi), mi), vi) in self
            .p
            .iter_mut()
            .zip(self.g)
            .zip(self.m.iter_mut())
            .zip(self.v.iter_mut())
        {
            *mi = b1 * *mi + one_m_b1 * gi;
            *vi = b2 * *vi + one_m_b2 * gi * gi;
            *pi -= step_size * *mi / (vi.sqrt() / bias2_sqrt + eps);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Tensor};

    /// A flat buffer over the variables `(name, values)`.
    fn params_of(vars: &[(&str, &[f32])]) -> FlatParams {
        let varmap = VarMap::new();
        for (name, values) in vars {
            let var = Var::from_tensor(&Tensor::new(*values, &Device::Cpu).unwrap()).unwrap();
            varmap.data().lock().unwrap().insert((*name).into(), var);
        }
        FlatParams::new(&varmap).unwrap()
    }

    /// One active range over the first `len` values.
    fn whole(len: usize) -> Vec<std::ops::Range<usize>> {
        std::iter::once(0..len).collect()
    }

    /// Adam with SB3's defaults but the learning rate `lr`.
    fn adam_at(params: &FlatParams, lr: f64) -> Adam {
        Adam::new(
            params,
            AdamConfig {
                lr,
                ..AdamConfig::default()
            },
        )
    }

    #[test]
    fn two_steps_match_hand_computation() {
        // lr 0.1, ε 1e−5, g₁ = 0.5, g₂ = −1.0, w₀ = 1.
        // t=1: m = 0.05, v = 2.5e−4, m̂ = 0.5, v̂ = 0.25 → w₁ = 1 − 0.1·0.5/(0.5 + 1e−5) = 0.90000199996...
        // t=2: m = 0.045 − 0.1 = −0.055, v = 2.4975e−4 + 1e−3 = 1.24975e−3,
        //      m̂ = −0.055/0.19 = −0.289473684..., v̂ = 1.24975e−3/1.999e−3 = 0.625187593...,
        //      √v̂ = 0.790688... → w₂ = w₁ + 0.1·0.289473684/(0.790688 + 1e−5).
        let mut params = params_of(&[("w", &[1.0])]);
        let mut adam = adam_at(&params, 0.1);
        adam.step(&mut params.values, &[0.5], &whole(1));
        let w1 = params.values[0];
        assert!((w1 - 0.900_002).abs() < 1e-6, "w1 = {w1}");
        adam.step(&mut params.values, &[-1.0], &whole(1));
        let w2 = params.values[0];
        let want = 0.900_002 + 0.1 * 0.289_473_68 / (0.790_688_2 + 1e-5);
        assert!((w2 - want).abs() < 2e-6, "w2 = {w2}, want {want}");
        let state = adam.state();
        assert_eq!(state.step, 2);
        assert!((state.m["w"][0] + 0.055).abs() < 1e-7);
        assert!(
            (state.v["w"][0] / 1.24975e-3 - 1.0).abs() < 1e-5,
            "v = {}",
            state.v["w"][0]
        );
    }

    /// Adam's first step moves a parameter by lr·g/(|g| + ε) whatever the gradient's size, so a
    /// group with its rate scaled by 3 moves three times as far, and the others as before.
    #[test]
    fn a_scaled_group_steps_by_its_own_rate() {
        let names = ["policy.w", "transition.gate.w", "transition.logits.w"];
        let mut params = params_of(&names.map(|n| (n, &[1.0f32][..])));
        let mut adam = adam_at(&params, 0.01);
        assert_eq!(adam.scale_lr("transition.", 3.0), 2);
        assert_eq!(adam.scale_lr("nothing.", 2.0), 0);
        assert_eq!(adam.lr_scales(), &[1.0, 3.0, 3.0]);
        adam.step(&mut params.values, &[0.5; 3], &whole(3));
        let moved: Vec<f32> = params.values.iter().map(|v| 1.0 - v).collect();
        let unit = 0.01 * 0.5 / (0.5 + 1e-5);
        assert!((moved[0] - unit).abs() < 1e-7, "{moved:?}");
        for m in &moved[1..] {
            assert!((m - 3.0 * unit).abs() < 3e-7, "{moved:?}");
        }
    }

    /// Parameters outside the active ranges (no gradient for this loss) keep their values and
    /// moments.
    #[test]
    fn inactive_parameters_are_left_alone() {
        let mut params = params_of(&[("a", &[1.0, 2.0]), ("b", &[3.0])]);
        let mut adam = adam_at(&params, 0.1);
        adam.step(&mut params.values, &[0.5, 0.5, 9.0], &whole(2));
        assert_eq!(params.values[2], 3.0);
        let state = adam.state();
        assert_eq!((state.m["b"][0], state.v["b"][0]), (0.0, 0.0));
        assert_ne!(params.values[0], 1.0);
    }

    #[test]
    fn state_round_trips_and_resumes_identically() {
        let mut a_params = params_of(&[("w", &[2.0])]);
        let mut a = Adam::new(&a_params, AdamConfig::default());
        a.step(&mut a_params.values, &[0.3], &whole(1));
        let json = serde_json::to_string(&a.state()).unwrap();
        let mut b_params = params_of(&[("w", &a_params.values.clone())]);
        let mut b = Adam::new(&b_params, AdamConfig::default());
        b.load_state(serde_json::from_str(&json).unwrap()).unwrap();
        a.step(&mut a_params.values, &[-0.7], &whole(1));
        b.step(&mut b_params.values, &[-0.7], &whole(1));
        assert_eq!(a_params.values, b_params.values);
        assert_eq!(a.state(), b.state());
    }

    #[test]
    fn mismatched_state_is_rejected() {
        let params = params_of(&[("w", &[0.0])]);
        let mut adam = Adam::new(&params, AdamConfig::default());
        let mut bad = adam.state();
        bad.m.insert("w".into(), vec![0.0, 0.0]);
        assert!(matches!(adam.load_state(bad), Err(OptimError::StateMismatch(_))));
        let mut extra = adam.state();
        extra.m.insert("other".into(), vec![0.0]);
        assert!(adam.load_state(extra).is_err());
        let mut nan = adam.state();
        nan.v.insert("w".into(), vec![f32::NAN]);
        assert!(adam.load_state(nan).is_err());
        assert_eq!(adam.state(), Adam::new(&params, AdamConfig::default()).state());
    }
}
