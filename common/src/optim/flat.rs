//! [`FlatParams`]: every parameter of a model in one flat f32 buffer, in sorted-name order, the
//! canonical copy that Adam steps, gradient clipping reads and checkpoints and weights are
//! serialised from (ARCHITECTURE.md, "The fast learner").
//!
//! The candle model keeps its own [`Var`]s, a view of this buffer: [`FlatParams::push`] writes
//! the buffer into them (after a step, so the candle losses and the acting copy see it), and
//! [`FlatParams::pull`] reads them back (after something set them, such as an initialiser).

use std::collections::HashMap;
use std::ops::Range;

use candle_core::backprop::GradStore;
use candle_core::{DType, Device, Tensor, Var};
use candle_nn::VarMap;

use super::{sorted_vars, OptimError};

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

    /// Reads the candle variables' current values into the buffer.
    pub fn pull(&mut self) -> Result<(), OptimError> {
        for ((_, var), r) in self.vars.iter().zip(&self.ranges) {
            let v = var.as_tensor().to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
            self.values[r.clone()].copy_from_slice(&v);
        }
        Ok(())
    }

    /// Writes the buffer into the candle variables (in their own dtype and device).
    pub fn push(&self) -> Result<(), OptimError> {
        for ((_, var), r) in self.vars.iter().zip(&self.ranges) {
            let t = Tensor::from_slice(&self.values[r.clone()], var.shape(), var.device())?.to_dtype(var.dtype())?;
            var.set(&t)?;
        }
        Ok(())
    }

    /// The parameters as named host tensors, the form safetensors serialises (sorted by name
    /// there, so equal values give equal bytes).
    pub fn tensors(&self) -> Result<HashMap<String, Tensor>, OptimError> {
        let mut out = HashMap::with_capacity(self.vars.len());
        for ((name, var), r) in self.vars.iter().zip(&self.ranges) {
            let t = Tensor::from_slice(&self.values[r.clone()], var.shape(), &Device::Cpu)?;
            out.insert(name.clone(), t);
        }
        Ok(out)
    }

    /// Sets every parameter from `tensors` (a checkpoint), which must name exactly these
    /// parameters with these shapes; on an error nothing is changed. Then writes the candle
    /// variables.
    pub fn load(&mut self, tensors: &HashMap<String, Tensor>) -> Result<(), OptimError> {
        let mut values = self.values.clone();
        for ((name, var), r) in self.vars.iter().zip(&self.ranges) {
            let t = tensors
                .get(name)
                .ok_or_else(|| OptimError::ParamsMismatch(format!("no parameter {name}")))?;
            if t.dims() != var.dims() {
                return Err(OptimError::ParamsMismatch(format!(
                    "parameter {name} has shape {:?}, the model {:?}",
                    t.dims(),
                    var.dims()
                )));
            }
            values[r.clone()].copy_from_slice(&t.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?);
        }
        if tensors.len() != self.vars.len() {
            return Err(OptimError::ParamsMismatch(format!(
                "{} parameters given, the model has {}",
                tensors.len(),
                self.vars.len()
            )));
        }
        self.values = values;
        self.push()
    }

    /// The candle gradients of `store` in this buffer's layout: `grads` gets a value for every
    /// parameter and `active` the range of each one that has a gradient (the others, like torch
    /// parameters whose `.grad` is `None`, are left out of clipping and the step).
    pub fn gather_grads(
        &self,
        store: &GradStore,
        grads: &mut Vec<f32>,
        active: &mut Vec<Range<usize>>,
    ) -> Result<(), OptimError> {
        grads.resize(self.len(), 0.0);
        active.clear();
        for ((_, var), r) in self.vars.iter().zip(&self.ranges) {
            if let Some(g) = store.get(var.as_tensor()) {
                let g = g.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
                if g.len() != r.len() {
                    return Err(OptimError::ParamsMismatch(format!(
                        "a gradient of {} values for a parameter of {}",
                        g.len(),
                        r.len()
                    )));
                }
                grads[r.clone()].copy_from_slice(&g);
                active.push(r.clone());
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Variables `b` (2 values) and `a` (3): the buffer is in name order, `a` first.
    fn two_vars() -> (VarMap, Var, Var) {
        let varmap = VarMap::new();
        let mut data = varmap.data().lock().unwrap();
        let b = Var::from_tensor(&Tensor::new(&[1.0f32, -2.0], &Device::Cpu).unwrap()).unwrap();
        let a = Var::from_tensor(&Tensor::new(&[[0.5f32, 0.25, -1.0]], &Device::Cpu).unwrap()).unwrap();
        data.insert("b".into(), b.clone());
        data.insert("a".into(), a.clone());
        drop(data);
        (varmap, a, b)
    }

    #[test]
    fn the_buffer_is_in_name_order_and_the_variables_are_its_view() {
        let (varmap, a, b) = two_vars();
        let mut flat = FlatParams::new(&varmap).unwrap();
        assert_eq!(flat.values, [0.5, 0.25, -1.0, 1.0, -2.0]);
        assert_eq!(flat.find("a").unwrap(), (0..3, &[1usize, 3][..]));
        assert_eq!(flat.find("b").unwrap().0, 3..5);
        assert!(flat.find("c").is_none());
        flat.values[4] = 7.0;
        flat.push().unwrap();
        assert_eq!(b.as_tensor().to_vec1::<f32>().unwrap(), [1.0, 7.0]);
        a.set(&Tensor::new(&[[9.0f32, 9.0, 9.0]], &Device::Cpu).unwrap())
            .unwrap();
        flat.pull().unwrap();
        assert_eq!(flat.values, [9.0, 9.0, 9.0, 1.0, 7.0]);
    }

    /// A gradient lands at its variable's place; a variable without one is not active.
    #[test]
    fn candle_gradients_are_gathered_into_the_layout() {
        let (varmap, _a, b) = two_vars();
        let flat = FlatParams::new(&varmap).unwrap();
        let coef = Tensor::new(&[3.0f32, 4.0], &Device::Cpu).unwrap();
        let store = b.as_tensor().mul(&coef).unwrap().sum_all().unwrap().backward().unwrap();
        let (mut grads, mut active) = (Vec::new(), vec![0..1, 1..2]);
        flat.gather_grads(&store, &mut grads, &mut active).unwrap();
        assert_eq!(active, std::slice::from_ref(&(3..5)));
        assert_eq!(&grads[3..], [3.0, 4.0]);
    }

    /// Serialised tensors load back; a checkpoint of another shape or with a missing or extra
    /// parameter is refused and changes nothing.
    #[test]
    fn tensors_round_trip_and_mismatches_are_refused_whole() {
        let (varmap, _a, b) = two_vars();
        let mut flat = FlatParams::new(&varmap).unwrap();
        let saved = flat.tensors().unwrap();
        flat.values.fill(0.0);
        flat.load(&saved).unwrap();
        assert_eq!(flat.values, [0.5, 0.25, -1.0, 1.0, -2.0]);
        assert_eq!(b.as_tensor().to_vec1::<f32>().unwrap(), [1.0, -2.0]);
        let mut wrong = saved.clone();
        wrong.insert("a".into(), Tensor::new(&[1.0f32, 2.0, 3.0], &Device::Cpu).unwrap());
        let mut missing = saved.clone();
        missing.remove("b");
        let mut extra = saved.clone();
        extra.insert("c".into(), Tensor::new(&[1.0f32], &Device::Cpu).unwrap());
        for bad in [wrong, missing, extra] {
            assert!(matches!(flat.load(&bad), Err(OptimError::ParamsMismatch(_))));
            assert_eq!(flat.values, [0.5, 0.25, -1.0, 1.0, -2.0]);
        }
    }
}
