//! The gymnasium bridge (ARCHITECTURE.md, "The gymnasium bridge"): `gym:ID` runs any gymnasium env object in the
//! acting loop through an embedded CPython (pyo3, cargo feature `gym`).
//!
//! The ids are always recognised, so a build without the feature can say what is missing.
//!
//! # Layout
//! - [`settings`]: [`GymParams`] (the `[gym]` config: imports, make kwargs), the venv lookup.
//! - [`python`]: the interpreter, the venv's site-packages, the bridge module (`bridge.py`).
//! - [`gym_env`]: [`GymEnv`], the `Environment` over one gymnasium env object.
//! - [`host`]: env host processes, bridged envs stepped in Python processes of their own.
//! - [`watchdog`]: the deadline on each call into an env (`gym.step_timeout`).
//! - [`mujoco_painter`]: pictures of the native MuJoCo envs, drawn by gymnasium's renderer.
pub mod settings;
pub mod watchdog;

#[cfg(feature = "gym")]
pub mod gym_env;
#[cfg(feature = "gym")]
pub mod host;
#[cfg(all(feature = "gym", feature = "mujoco"))]
pub mod mujoco_painter;
#[cfg(feature = "gym")]
pub mod python;

#[cfg(feature = "gym")]
pub use gym_env::GymEnv;
pub use settings::{configure, params, python_venv, GymParams};

#[cfg(feature = "gym")]
pub use host::host_envs;

/// Without the `gym` feature there are no bridged envs to host: only "none" is accepted.
#[cfg(not(feature = "gym"))]
pub fn host_envs(n: usize) -> Result<(), String> {
    if n > 1 {
        Err("env host processes need a build with the `gym` feature".to_owned())
    } else {
        Ok(())
    }
}

/// The prefix that routes an env id to the bridge: `gym:LunarLander-v3`.
pub const GYM_PREFIX: &str = "gym:";

/// The gymnasium id inside a `gym:` id, if it is one (and not empty).
pub fn gym_id(id: &str) -> Option<&str> {
    id.strip_prefix(GYM_PREFIX).filter(|rest| !rest.trim().is_empty())
}
