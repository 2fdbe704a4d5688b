//! Named tensors of a checkpoint, checked against the shapes the spec implies, so a checkpoint
//! of another architecture is an error, not a silent misread.

use candle_core::{DType, Tensor};

use super::spec::ModelError;

/// A named tensor, checked against the shape the spec implies.
pub(crate) fn fetch(get: &dyn Fn(&str) -> Option<Tensor>, name: &str, shape: &[usize]) -> Result<Tensor, ModelError> {
    let t = get(name).ok_or_else(|| ModelError::MissingParam(name.to_string()))?;
    if t.dims() != shape {
        return Err(ModelError::ParamShape {
            name: name.to_string(),
            expected: shape.to_vec(),
            got: t.dims().to_vec(),
        });
    }
    Ok(t)
}

/// A named tensor as f32 values, checked against the shape the spec implies.
pub fn read(get: &dyn Fn(&str) -> Option<Tensor>, name: &str, shape: &[usize]) -> Result<Vec<f32>, ModelError> {
    Ok(fetch(get, name, shape)?
        .to_dtype(DType::F32)?
        .flatten_all()?
        .to_vec1::<f32>()?)
}
