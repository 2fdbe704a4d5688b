//! Pictures of a native MuJoCo env (`HalfCheetah-v5`, …) for evaluation videos, drawn by
//! gymnasium's own MuJoCo renderer: its env of the same id is put in the native env's state
//! (qpos, qvel) and rendered offscreen (OSMesa, a software OpenGL, unless `MUJOCO_GL` says
//! otherwise), so the picture is gymnasium's for the same state.
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use super::python::{bridge_class, one_line, picture};
use crate::error::EnvError;
use crate::render::Frame;

/// A gymnasium env of one id kept for drawing.
#[derive(Debug)]
pub struct MujocoPainter {
    id: String,
    painter: Py<PyAny>,
}

impl MujocoPainter {
    /// gymnasium's `id` env made with `render_mode="rgb_array"`.
    pub fn new(id: &str) -> Result<Self, EnvError> {
        let fail = |reason: String| EnvError::Gym {
            id: id.to_owned(),
            reason: format!("drawing the native env through gymnasium: {reason}"),
        };
        Python::attach(|py| {
            let class = bridge_class(py, &[]).map_err(fail)?;
            let painter = class
                .call_method1(intern!(py, "painter"), (id,))
                .map_err(|e| fail(one_line(py, &e)))?;
            Ok(Self {
                id: id.to_owned(),
                painter: painter.unbind(),
            })
        })
    }

    /// The picture of the state (qpos, qvel).
    pub fn paint(&self, qpos: &[f64], qvel: &[f64]) -> Result<Frame, EnvError> {
        let bytes = |v: &[f64]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        Python::attach(|py| {
            self.painter
                .bind(py)
                .call_method1(
                    intern!(py, "paint"),
                    (PyBytes::new(py, &bytes(qpos)), PyBytes::new(py, &bytes(qvel))),
                )
                .and_then(|v| picture(&v))
                .map_err(|e| one_line(py, &e))?
                .ok_or_else(|| "gymnasium's renderer gave no picture".to_owned())
        })
        .map_err(|reason: String| EnvError::Gym {
            id: self.id.clone(),
            reason,
        })
    }
}
