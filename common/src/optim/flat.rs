//! Every parameter of a [`VarMap`] in one flat f32 buffer, in sorted-name order (the order
//! [`super::Adam`], the clipping and checkpoints use), and Adam over that buffer.
//!
//! The fast learner path (ARCHITECTURE.md, "The fast learner") runs its minibatch steps on these buffers and
//! only copies them into the candle variables and the [`super::AdamState`] once per update, so
//! checkpoints, weights publishing and the candle reference see the same parameters.

use std::ops::Range;

use candle_core::{DType, Tensor, Var};
use candle_nn::VarMap;

use super::adam::AdamCoefs;
use super::{sorted_vars, Adam, AdamConfig, OptimError};

/// The parameters of a model as one buffer, with each variable's place in it.
#[derive(Debug)]
pub struct FlatParams {
    vars: Vec<(String, Var)>,
    ranges: Vec<Range<usize>>,
    /// The values, variable after variable, each row-major.
    pub values: Vec<f32>,
}

impl FlatParams {
    /// Lays out and reads every variable of `varmap` (cast to f32).
    pub fn new(varmap: &VarMap) -> Result<Self, OptimError> {
        let vars = sorted_vars(varmap)?;
        let mut ranges = Vec::with_capacity(vars.len());
        let mut end = 0;
        for (_, var) in &vars {
            ranges.push(end..end + var.elem_count());
            end += var.elem_count();
        }
        let mut flat = Self {
            vars,
            ranges,
            values: vec![0.0; end],
        };
        flat.pull()?;
        Ok(flat)
    }

    /// Number of scalars.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Whether there are no parameters.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Where the variable `name` lies and its shape; `None` if there is no such variable.
    pub fn find(&self, name: &str) -> Option<(Range<usize>, &[usize])> {
        let i = self.vars.binary_search_by(|(n, _)| n.as_str().cmp(name)).ok()?;
        Some((self.ranges[i].clone(), self.vars[i].1.dims()))
    }

    /// Names and ranges in buffer order.
    pub fn entries(&self) -> impl Iterator<Item = (&str, Range<usize>)> {
        self.vars
            .iter()
            .zip(&self.ranges)
            .map(|((n, _), r)| (n.as_str(), r.clone()))
    }

    /// Reads the variables' current values into the buffer.
    pub fn pull(&mut self) -> Result<(), OptimError> {
        for ((_, var), r) in self.vars.iter().zip(&self.ranges) {
            let v = var.as_tensor().to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
            self.values[r.clone()].copy_from_slice(&v);
        }
        Ok(())
    }

    /// Writes the buffer back into the variables (in their own dtype).
    pub fn push(&self) -> Result<(), OptimError> {
        for ((_, var), r) in self.vars.iter().zip(&self.ranges) {
            let t = Tensor::from_slice(&self.values[r.clone()], var.shape(), var.device())?.to_dtype(var.dtype())?;
            var.set(&t)?;
        }
        Ok(())
    }
}

/// Adam's moments laid out like a [`FlatParams`] buffer; the step arithmetic is [`Adam`]'s.
#[derive(Debug, Default)]
pub struct FlatAdam {
    config: AdamConfig,
    step: u64,
    m: Vec<f32>,
    v: Vec<f32>,
    /// The buffer cut into runs of variables that share a learning-rate multiplier
    /// ([`Adam::scale_lr`]); one run over everything when no group is scaled.
    groups: Vec<(Range<usize>, f64)>,
}

impl FlatAdam {
    /// Copies the hyperparameters, step count and moments of `adam` into the layout of `params`.
    pub fn pull(&mut self, adam: &Adam, params: &FlatParams) -> Result<(), OptimError> {
        let state = adam.state();
        self.config = adam.config();
        self.step = state.step;
        self.m.resize(params.len(), 0.0);
        self.v.resize(params.len(), 0.0);
        self.groups.clear();
        for (name, r) in params.entries() {
            let i = adam
                .names()
                .binary_search_by(|n| n.as_str().cmp(name))
                .map_err(|_| OptimError::StateMismatch(format!("Adam has no {name:?}")))?;
            let scale = adam.lr_scales()[i];
            // Entries tile the buffer in order, so a run grows by the next entry's range.
            match self.groups.last_mut() {
                Some((run, s)) if *s == scale => run.end = r.end,
                _ => self.groups.push((r.clone(), scale)),
            }
            for (moment, map, dst) in [("m", &state.m, &mut self.m), ("v", &state.v, &mut self.v)] {
                let src = map
                    .get(name)
                    .filter(|s| s.len() == r.len())
                    .ok_or_else(|| OptimError::StateMismatch(format!("{moment} of {name:?}")))?;
                dst[r.clone()].copy_from_slice(src);
            }
        }
        Ok(())
    }

    /// Writes the step count and moments back into `adam`.
    pub fn push(&self, adam: &mut Adam, params: &FlatParams) -> Result<(), OptimError> {
        let mut state = adam.state();
        state.step = self.step;
        for (name, r) in params.entries() {
            state.m.insert(name.to_string(), self.m[r.clone()].to_vec());
            state.v.insert(name.to_string(), self.v[r.clone()].to_vec());
        }
        adam.load_state(state)
    }

    /// One Adam step on the `active` ranges of `params` (those that have a gradient; the others
    /// are left alone, as [`Adam::step`] leaves parameters without a gradient).
    /// The update is element-wise, so cutting a range where the multiplier changes leaves every
    /// element's arithmetic as [`Adam::step`]'s.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32], active: &[Range<usize>]) {
        self.step += 1;
        for (group, scale) in &self.groups {
            let coefs = AdamCoefs::new(&self.config, self.step, *scale);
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
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    /// Two variables stepped through the flat buffer end where [`Adam::step`] takes them, with
    /// and without a scaled learning rate on one of them, and whether the active ranges follow
    /// the variables or run across both.
    #[test]
    fn flat_steps_equal_adam_steps() {
        let across: Vec<Range<usize>> = std::iter::once(0..5).collect();
        for (scale, active) in [(1.0, vec![0..3, 3..5]), (2.5, vec![0..3, 3..5]), (2.5, across)] {
            flat_steps_equal_adam_steps_with(scale, &active);
        }
    }

    fn flat_steps_equal_adam_steps_with(scale: f64, active: &[Range<usize>]) {
        let make = || {
            let varmap = VarMap::new();
            let mut data = varmap.data().lock().unwrap();
            for (name, v) in [("b", vec![1.0f32, -2.0]), ("a", vec![0.5f32, 0.25, -1.0])] {
                let t = Tensor::new(v.as_slice(), &Device::Cpu).unwrap();
                data.insert(name.into(), Var::from_tensor(&t).unwrap());
            }
            drop(data);
            varmap
        };
        let (map_a, map_b) = (make(), make());
        let mut reference = Adam::new(&map_a, AdamConfig::default()).unwrap();
        let mut adam_b = Adam::new(&map_b, AdamConfig::default()).unwrap();
        assert_eq!(reference.scale_lr("b", scale), 1);
        assert_eq!(adam_b.scale_lr("b", scale), 1);
        let mut flat = FlatParams::new(&map_b).unwrap();
        assert_eq!(flat.find("a").unwrap().0, 0..3);
        assert_eq!(flat.find("b").unwrap().0, 3..5);
        let mut opt = FlatAdam::default();
        opt.pull(&adam_b, &flat).unwrap();
        let grads = [0.3f32, -0.1, 0.7, 2.0, -0.5];
        for _ in 0..3 {
            // Reference: the loss Σ g·w has gradient g.
            let vars = reference.vars().to_vec();
            let loss = vars[0]
                .as_tensor()
                .mul(&Tensor::new(&grads[..3], &Device::Cpu).unwrap())
                .unwrap()
                .sum_all()
                .unwrap()
                .add(
                    &vars[1]
                        .as_tensor()
                        .mul(&Tensor::new(&grads[3..], &Device::Cpu).unwrap())
                        .unwrap()
                        .sum_all()
                        .unwrap(),
                )
                .unwrap();
            reference.step(&loss.backward().unwrap()).unwrap();
            let mut values = std::mem::take(&mut flat.values);
            opt.step(&mut values, &grads, active);
            flat.values = values;
        }
        flat.push().unwrap();
        opt.push(&mut adam_b, &flat).unwrap();
        assert_eq!(adam_b.state(), reference.state());
        let read = |m: &VarMap| FlatParams::new(m).unwrap().values;
        assert_eq!(read(&map_a), read(&map_b));
    }
}
