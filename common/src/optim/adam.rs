//! Adam (Kingma & Ba), with torch's update order:
//! `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`,
//! `θ ← θ − (lr / (1−β₁ᵗ)) · m / (√v / √(1−β₂ᵗ) + ε)`.
//!
//! No weight decay (candle's `ParamsAdamW::default()` has 0.01, which is not Adam). The
//! parameters are the named variables of a [`VarMap`] in sorted-name order, and the moments are
//! kept by name in an [`AdamState`] that checkpoints serialise. The update runs as plain f32
//! loops: for the few-thousand-parameter nets here that is cheaper than candle op dispatch.

use std::collections::BTreeMap;

use candle_core::backprop::GradStore;
use candle_core::{DType, Tensor, Var};
use candle_nn::VarMap;
use serde::{Deserialize, Serialize};

use super::OptimError;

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

/// Adam over the variables of a [`VarMap`].
#[derive(Debug)]
pub struct Adam {
    config: AdamConfig,
    names: Vec<String>,
    vars: Vec<Var>,
    /// Per-variable multiplier of the learning rate (1 unless [`Adam::scale_lr`] set it), in the
    /// order of `names`. Hyperparameters, not state: a run sets them from its config.
    lr_scales: Vec<f64>,
    state: AdamState,
}

/// The variables of `varmap` sorted by name: the deterministic parameter order that the
/// optimiser, gradient clipping and checkpoints share (`VarMap::all_vars` is in hash order).
pub fn sorted_vars(varmap: &VarMap) -> Result<Vec<(String, Var)>, OptimError> {
    let data = varmap.data().lock().map_err(|_| OptimError::Poisoned)?;
    let mut vars: Vec<(String, Var)> = data.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(vars)
}

impl Adam {
    /// An optimiser over every variable currently in `varmap` (variables added later are not
    /// seen), with zero moments.
    pub fn new(varmap: &VarMap, config: AdamConfig) -> Result<Self, OptimError> {
        let (names, vars): (Vec<String>, Vec<Var>) = sorted_vars(varmap)?.into_iter().unzip();
        let mut state = AdamState::default();
        for (name, var) in names.iter().zip(&vars) {
            state.m.insert(name.clone(), vec![0.0; var.elem_count()]);
            state.v.insert(name.clone(), vec![0.0; var.elem_count()]);
        }
        let lr_scales = vec![1.0; names.len()];
        Ok(Self {
            config,
            names,
            vars,
            lr_scales,
            state,
        })
    }

    /// Multiplies the learning rate of every variable whose name starts with `prefix` by `scale`
    /// (a parameter group, as in torch's `param_groups`); the schedule still sets the base rate.
    /// Returns how many variables it applies to, so a caller can tell a prefix that matches
    /// nothing.
    pub fn scale_lr(&mut self, prefix: &str, scale: f64) -> usize {
        let mut matched = 0;
        for (name, s) in self.names.iter().zip(&mut self.lr_scales) {
            if name.starts_with(prefix) {
                *s = scale;
                matched += 1;
            }
        }
        matched
    }

    /// The learning-rate multipliers, one per variable in [`Adam::names`] order.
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

    /// The optimised variables in sorted-name order (e.g. for [`super::clip_grad_norm`]).
    pub fn vars(&self) -> &[Var] {
        &self.vars
    }

    /// Names of the optimised variables, sorted.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// A copy of the resumable state, for checkpoints.
    pub fn state(&self) -> AdamState {
        self.state.clone()
    }

    /// Restores a checkpointed state; it must name exactly this optimiser's parameters with
    /// matching sizes, otherwise nothing is changed.
    pub fn load_state(&mut self, state: AdamState) -> Result<(), OptimError> {
        for (name, var) in self.names.iter().zip(&self.vars) {
            for (moment, map) in [("m", &state.m), ("v", &state.v)] {
                let got = map
                    .get(name)
                    .ok_or_else(|| OptimError::StateMismatch(format!("no {moment} for {name:?}")))?;
                if got.len() != var.elem_count() {
                    return Err(OptimError::StateMismatch(format!(
                        "{moment} of {name:?} has {} values, the parameter has {}",
                        got.len(),
                        var.elem_count()
                    )));
                }
                if got.iter().any(|x| !x.is_finite()) {
                    return Err(OptimError::StateMismatch(format!("{moment} of {name:?} is not finite")));
                }
            }
        }
        if state.m.len() != self.names.len() || state.v.len() != self.names.len() {
            return Err(OptimError::StateMismatch(
                "state names parameters this model does not have".into(),
            ));
        }
        self.state = state;
        Ok(())
    }

    /// One Adam step from `grads` (e.g. `loss.backward()`); parameters without a gradient are
    /// left untouched, like torch parameters whose `.grad` is `None`.
    pub fn step(&mut self, grads: &GradStore) -> Result<(), OptimError> {
        self.state.step += 1;
        for ((name, var), &scale) in self.names.iter().zip(&self.vars).zip(&self.lr_scales) {
            let Some(grad) = grads.get(var.as_tensor()) else {
                continue;
            };
            let coefs = AdamCoefs::new(&self.config, self.state.step, scale);
            let g = grad.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
            let mut p = var.as_tensor().to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
            let m = self
                .state
                .m
                .get_mut(name)
                .ok_or_else(|| OptimError::StateMismatch(name.clone()))?;
            let v = self
                .state
                .v
                .get_mut(name)
                .ok_or_else(|| OptimError::StateMismatch(name.clone()))?;
            if g.len() != p.len() || m.len() != p.len() || v.len() != p.len() {
                return Err(OptimError::StateMismatch(format!("sizes of {name:?} changed")));
            }
            coefs.apply(&mut p, &g, m, v);
            let updated = Tensor::from_vec(p, var.shape(), var.device())?.to_dtype(var.dtype())?;
            var.set(&updated)?;
        }
        Ok(())
    }
}

/// The f32 constants of Adam step `t`, shared by [`Adam::step`] and the flat-buffer
/// [`super::FlatAdam`] so both apply exactly the same arithmetic.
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
    use candle_core::Device;

    fn one_param_map(value: f32) -> (VarMap, Var) {
        let varmap = VarMap::new();
        let var = Var::from_tensor(&Tensor::new(&[value], &Device::Cpu).unwrap()).unwrap();
        varmap.data().lock().unwrap().insert("w".into(), var.clone());
        (varmap, var)
    }

    /// Gradient store holding `g` for `var`, built from the loss g·w.
    fn grads_of(var: &Var, g: f32) -> GradStore {
        var.as_tensor()
            .affine(f64::from(g), 0.0)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap()
    }

    /// Adam with SB3's defaults but the learning rate `lr`.
    fn adam_at(varmap: &VarMap, lr: f64) -> Adam {
        Adam::new(
            varmap,
            AdamConfig {
                lr,
                ..AdamConfig::default()
            },
        )
        .unwrap()
    }

    #[test]
    fn two_steps_match_hand_computation() {
        // lr 0.1, ε 1e−5, g₁ = 0.5, g₂ = −1.0, w₀ = 1.
        // t=1: m = 0.05, v = 2.5e−4, m̂ = 0.5, v̂ = 0.25 → w₁ = 1 − 0.1·0.5/(0.5 + 1e−5) = 0.90000199996...
        // t=2: m = 0.045 − 0.1 = −0.055, v = 2.4975e−4 + 1e−3 = 1.24975e−3,
        //      m̂ = −0.055/0.19 = −0.289473684..., v̂ = 1.24975e−3/1.999e−3 = 0.625187593...,
        //      √v̂ = 0.790688... → w₂ = w₁ + 0.1·0.289473684/(0.790688 + 1e−5).
        let (varmap, var) = one_param_map(1.0);
        let mut adam = adam_at(&varmap, 0.1);
        adam.step(&grads_of(&var, 0.5)).unwrap();
        let w1 = var.as_tensor().to_vec1::<f32>().unwrap()[0];
        assert!((w1 - 0.900_002).abs() < 1e-6, "w1 = {w1}");
        adam.step(&grads_of(&var, -1.0)).unwrap();
        let w2 = var.as_tensor().to_vec1::<f32>().unwrap()[0];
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
        let varmap = VarMap::new();
        let mut vars = Vec::new();
        for name in ["policy.w", "transition.gate.w", "transition.logits.w"] {
            let var = Var::from_tensor(&Tensor::new(&[1.0f32], &Device::Cpu).unwrap()).unwrap();
            varmap.data().lock().unwrap().insert(name.into(), var.clone());
            vars.push(var);
        }
        let mut adam = adam_at(&varmap, 0.01);
        assert_eq!(adam.scale_lr("transition.", 3.0), 2);
        assert_eq!(adam.scale_lr("nothing.", 2.0), 0);
        assert_eq!(adam.lr_scales(), &[1.0, 3.0, 3.0]);
        let loss = vars
            .iter()
            .map(|v| v.as_tensor().affine(0.5, 0.0).unwrap())
            .reduce(|a, b| (a + b).unwrap());
        adam.step(&loss.unwrap().sum_all().unwrap().backward().unwrap())
            .unwrap();
        let moved: Vec<f32> = vars
            .iter()
            .map(|v| 1.0 - v.as_tensor().to_vec1::<f32>().unwrap()[0])
            .collect();
        let unit = 0.01 * 0.5 / (0.5 + 1e-5);
        assert!((moved[0] - unit).abs() < 1e-7, "{moved:?}");
        for m in &moved[1..] {
            assert!((m - 3.0 * unit).abs() < 3e-7, "{moved:?}");
        }
    }

    #[test]
    fn state_round_trips_and_resumes_identically() {
        let (map_a, var_a) = one_param_map(2.0);
        let mut a = Adam::new(&map_a, AdamConfig::default()).unwrap();
        a.step(&grads_of(&var_a, 0.3)).unwrap();
        let json = serde_json::to_string(&a.state()).unwrap();
        let (map_b, var_b) = one_param_map(var_a.as_tensor().to_vec1::<f32>().unwrap()[0]);
        let mut b = Adam::new(&map_b, AdamConfig::default()).unwrap();
        b.load_state(serde_json::from_str(&json).unwrap()).unwrap();
        a.step(&grads_of(&var_a, -0.7)).unwrap();
        b.step(&grads_of(&var_b, -0.7)).unwrap();
        assert_eq!(
            var_a.as_tensor().to_vec1::<f32>().unwrap(),
            var_b.as_tensor().to_vec1::<f32>().unwrap()
        );
    }

    #[test]
    fn mismatched_state_is_rejected() {
        let (varmap, _) = one_param_map(0.0);
        let mut adam = Adam::new(&varmap, AdamConfig::default()).unwrap();
        let mut bad = adam.state();
        bad.m.insert("w".into(), vec![0.0, 0.0]);
        assert!(matches!(adam.load_state(bad), Err(OptimError::StateMismatch(_))));
        let mut extra = adam.state();
        extra.m.insert("other".into(), vec![0.0]);
        assert!(adam.load_state(extra).is_err());
    }
}
