//! The embedded interpreter: started on first use (pyo3 `auto-initialize`), given the venv's
//! site-packages, and loaded once with the bridge module (`bridge.py`).
//!
//! Python lives only in the process that steps envs (the in-process learner, or an actor);
//! one interpreter per process, so parallel stepping comes from env host processes
//! ([`super::host`]) or actor processes (ARCHITECTURE.md, "The gymnasium bridge").
use super::settings::python_venv;
use crate::render::Frame;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBytes, PyModule};
use std::ffi::CString;
use std::sync::{Mutex, MutexGuard, PoisonError};

/// The bridge's source, compiled into the binary so no Python file has to be found at run time.
pub(super) const BRIDGE_SOURCE: &str = include_str!("bridge.py");
/// The Atari preprocessing the bridge imports (`soap_gym_atari`), compiled in the same way.
// One file for both users: the bridge's preprocessing here, `soap_rl.make_env` in the Python
// package.
pub(super) const ATARI_SOURCE: &str = include_str!("../../../python/soap_rl/atari.py");

/// The `Bridge` class, loaded once per process (or why it could not be). A `PyOnceLock`: a
/// thread waiting for another's first load detaches from the interpreter, so they cannot
/// deadlock on the GIL.
static BRIDGE_CLASS: PyOnceLock<Result<Py<PyAny>, String>> = PyOnceLock::new();

/// Held for the whole of every call into a bridged env, whatever thread makes it (acting lanes
/// step envs on several): the calls then do not pass the interpreter's lock back and forth
/// inside a step (OpenCV and numpy release it mid-step, and a thread that waits for it takes
/// up to the 5 ms switch interval), and a waiting thread waits outside the interpreter, free to
/// run Rust meanwhile. Taken before attaching, never while attached.
static ONE_CALL: Mutex<()> = Mutex::new(());

/// The turn of one call into a bridged env (see [`ONE_CALL`]).
pub(super) fn one_call() -> MutexGuard<'static, ()> {
    ONE_CALL.lock().unwrap_or_else(PoisonError::into_inner)
}

/// A Python exception as one line: `TypeName: message`.
pub fn one_line(py: Python<'_>, err: &PyErr) -> String {
    let text = err
        .value(py)
        .str()
        .map(|s| s.to_string())
        .unwrap_or_else(|_| "<unprintable exception>".to_owned());
    let name = err
        .get_type(py)
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "Exception".to_owned());
    format!("{name}: {text}")
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

/// A picture as the bridge returns one, `(height, width, RGB bytes)` or None (`rgb_picture` in
/// bridge.py).
pub fn picture(value: &Bound<'_, PyAny>) -> PyResult<Option<Frame>> {
    let picture: Option<(usize, usize, Bound<'_, PyBytes>)> = value.extract()?;
    Ok(picture.map(|(height, width, rgb)| Frame {
        width,
        height,
        rgb: rgb.as_bytes().to_vec(),
        strip: false,
    }))
}

/// The `Bridge` class, after adding the venv and importing `imports` (each a module that
/// registers gymnasium ids on import). Errors are one line naming what failed.
pub fn bridge_class<'py>(py: Python<'py>, imports: &[String]) -> Result<Bound<'py, PyAny>, String> {
    let class = BRIDGE_CLASS.get_or_init(py, || load(py).map_err(|e| e.to_string()));
    let class = class.as_ref().map_err(Clone::clone)?.bind(py).clone();
    for module in imports {
        py.import(module.as_str())
            .map_err(|e| format!("cannot import `{module}` (--gym-import): {}", one_line(py, &e)))?;
    }
    Ok(class)
}

/// Why the bridge itself could not load.
#[derive(Debug, thiserror::Error)]
enum LoadError {
    #[error("{0}")]
    Venv(String),
    #[error("cannot load gymnasium into the embedded Python {version} ({venv}): {message}")]
    Module {
        version: String,
        venv: String,
        message: String,
    },
}

fn load(py: Python<'_>) -> Result<Py<PyAny>, LoadError> {
    let sys = py.import("sys").map_err(|e| LoadError::Venv(one_line(py, &e)))?;
    let version: (u32, u32) = sys
        .getattr("version_info")
        .and_then(|v| Ok((v.getattr("major")?.extract()?, v.getattr("minor")?.extract()?)))
        .map_err(|e| LoadError::Venv(one_line(py, &e)))?;
    let version = format!("{}.{}", version.0, version.1);
    let venv = python_venv();
    if let Some(dir) = &venv {
        let site_packages = dir.join("lib").join(format!("python{version}")).join("site-packages");
        if !site_packages.is_dir() {
            return Err(LoadError::Venv(format!(
                "Python venv {} has no {} (this build embeds Python {version}; point --python-venv or \
                 SOAP_PYTHON_VENV at a venv of that version)",
                dir.display(),
                site_packages.display()
            )));
        }
        py.import("site")
            .and_then(|site| site.call_method1("addsitedir", (site_packages.to_string_lossy().as_ref(),)))
            .map_err(|e| LoadError::Venv(one_line(py, &e)))?;
    }
    let module_error = |e: PyErr| LoadError::Module {
        version: version.clone(),
        venv: venv
            .as_ref()
            .map_or("no venv".to_owned(), |d| format!("venv {}", d.display())),
        message: one_line(py, &e),
    };
    // Loaded first and registered under its module name, so bridge.py's `import` finds it.
    let atari_code = CString::new(ATARI_SOURCE).expect("atari.py has no NUL byte");
    let atari = PyModule::from_code(py, &atari_code, c"soap_gym_atari.py", c"soap_gym_atari").map_err(module_error)?;
    sys.getattr("modules")
        .and_then(|modules| modules.set_item("soap_gym_atari", atari))
        .map_err(module_error)?;
    let code = CString::new(BRIDGE_SOURCE).expect("bridge.py has no NUL byte");
    let module = PyModule::from_code(py, &code, c"soap_gym_bridge.py", c"soap_gym_bridge").map_err(module_error)?;
    Ok(module.getattr("Bridge").map_err(module_error)?.unbind())
}
