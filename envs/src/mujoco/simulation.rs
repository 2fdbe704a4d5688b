//! The MuJoCo side of every gymnasium v5 env: gymnasium's `MujocoEnv` base class over mujoco-rs.
//!
//! ```text
//! reset:  mj_resetData;  qpos ← qpos0 + noise, qvel ← 0 + noise;  mj_forward
//! step:   ctrl ← a (f32 widened to f64);  mj_step × frame_skip;  mj_rnePostConstraint
//! dt   =  opt.timestep · frame_skip
//! ```
//! exactly the calls `gymnasium.envs.mujoco.MujocoEnv` makes, so with the same libmujoco and
//! MJCF file every field of `mjData` evolves bit for bit as in gymnasium. Note that `xpos`,
//! `xipos` and friends are then those of the last sub-step's position stage (before its
//! integration), as gymnasium reads them too.
//!
//! The MJCF files are gymnasium's own (`gymnasium/envs/mujoco/assets/`), found at run time in
//! the directory named by `SOAP_MUJOCO_ASSETS` (or the one the build was configured with).
use std::path::PathBuf;
use std::sync::{Arc, Once};

use mujoco_rs::prelude::{set_log_handler, MjData, MjLogMessage, MjModel, MjtLogLevel, MjtState};

use crate::error::EnvError;

/// Environment variable naming the directory that holds gymnasium's MJCF files.
pub const ASSETS_ENV: &str = "SOAP_MUJOCO_ASSETS";

/// `mjSTATE_INTEGRATION`: everything `mj_step` reads from `mjData` (time, qpos, qvel, act,
/// warm start, controls, applied forces, ...), so restoring it continues a run bit for bit.
const INTEGRATION_STATE: u32 = MjtState::mjSTATE_INTEGRATION as u32;

/// One loaded model and its simulation data. Clones share the (read-only) model.
#[derive(Clone)]
pub struct Simulation {
    model: Arc<MjModel>,
    data: MjData<Arc<MjModel>>,
}

impl std::fmt::Debug for Simulation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Simulation")
            .field("time", &self.data.time())
            .field("qpos", &self.data.qpos())
            .field("qvel", &self.data.qvel())
            .finish()
    }
}

/// The assets directory: `SOAP_MUJOCO_ASSETS` at run time, else its value when this crate was
/// built (the Makefile sets it), else an error naming the setup target.
pub fn assets_dir() -> Result<PathBuf, EnvError> {
    std::env::var_os(ASSETS_ENV)
        .map(PathBuf::from)
        .or_else(|| option_env!("SOAP_MUJOCO_ASSETS").map(PathBuf::from))
        .ok_or_else(|| EnvError::InvalidParameter {
            reason: format!(
                "MuJoCo assets not found: set {ASSETS_ENV} to gymnasium's envs/mujoco/assets \
                 directory (`make mujoco-setup` links it to .build/mujoco/assets)"
            ),
        })
}

impl Simulation {
    /// Loads `xml_file` from the assets directory (gymnasium's `MjModel.from_xml_path`) and
    /// makes fresh data for it, in the state `mj_makeData` leaves (qpos = qpos0, qvel = 0).
    pub fn load(xml_file: &str) -> Result<Self, EnvError> {
        route_mujoco_messages();
        let path = assets_dir()?.join(xml_file);
        let model = MjModel::from_xml(&path).map_err(|err| EnvError::InvalidParameter {
            reason: format!(
                "cannot load MuJoCo model {} (assets dir: {ASSETS_ENV}, linked by `make mujoco-setup`): {err:?}",
                path.display()
            ),
        })?;
        let model = Arc::new(model);
        let data = MjData::new(model.clone());
        Ok(Self { model, data })
    }

    /// The model, for constants (body masses, control ranges, sizes).
    pub fn model(&self) -> &MjModel {
        &self.model
    }

    /// The simulation data, for reading observations and reward terms.
    pub fn data(&self) -> &MjData<Arc<MjModel>> {
        &self.data
    }

    /// Number of generalised coordinates.
    pub fn nq(&self) -> usize {
        self.model.ffi().nq as usize
    }

    /// Number of degrees of freedom.
    pub fn nv(&self) -> usize {
        self.model.ffi().nv as usize
    }

    /// Number of actuators, the action dimension.
    pub fn nu(&self) -> usize {
        self.model.ffi().nu as usize
    }

    /// `qpos0`, gymnasium's `init_qpos` (the data of a fresh `mj_makeData`).
    pub fn init_qpos(&self) -> Vec<f64> {
        self.model.qpos0().to_vec()
    }

    /// Control bounds narrowed to f32, as gymnasium's action space (`actuator_ctrlrange`).
    pub fn ctrl_range(&self) -> (Vec<f32>, Vec<f32>) {
        self.model
            .actuator_ctrlrange()
            .iter()
            .map(|[lo, hi]| (*lo as f32, *hi as f32))
            .unzip()
    }

    /// gymnasium's `dt` = `opt.timestep · frame_skip`.
    pub fn dt(&self, frame_skip: usize) -> f64 {
        self.model.opt().timestep * frame_skip as f64
    }

    /// gymnasium's reset without the noise: `mj_resetData`, then `set_state(qpos, qvel)`,
    /// which assigns both and calls `mj_forward`. Lengths must be nq and nv.
    pub fn reset_to(&mut self, qpos: &[f64], qvel: &[f64]) {
        self.data.reset();
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        self.data.forward();
    }

    /// gymnasium's `do_simulation(action, frame_skip)`: the action (f32, as the action space's
    /// dtype) becomes `ctrl` in f64, then `frame_skip` `mj_step`s and `mj_rnePostConstraint`
    /// (which fills `cfrc_ext` for the contact terms).
    pub fn step(&mut self, action: &[f32], frame_skip: usize) {
        for (c, &a) in self.data.ctrl_mut().iter_mut().zip(action) {
            *c = f64::from(a);
        }
        for _ in 0..frame_skip {
            self.data.step();
        }
        self.data.rne_post_constraint();
    }

    /// The full integration state (`mj_getState(mjSTATE_INTEGRATION)`), for checkpoints.
    pub fn integration_state(&self) -> Vec<f64> {
        self.data.state(INTEGRATION_STATE).into_vec()
    }

    /// Restores a state from [`Simulation::integration_state`]; a wrong length is an error.
    pub fn set_integration_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        let expected = self.model.state_size(INTEGRATION_STATE);
        if state.len() != expected {
            return Err(EnvError::BufferLength {
                what: "MuJoCo integration state",
                expected,
                got: state.len(),
            });
        }
        self.data
            .set_state(state, INTEGRATION_STATE)
            .map_err(|err| EnvError::InvalidParameter {
                reason: format!("cannot restore the MuJoCo state: {err:?}"),
            })
    }
}

/// MuJoCo's default handler prints every warning and appends it to `MUJOCO_LOG.TXT` in the
/// working directory. Route warnings and errors to stderr instead, minus the deprecation
/// warning gymnasium's own XMLs trigger on every load (`settotalmass`; gymnasium loads the
/// same files and gets the same model).
fn route_mujoco_messages() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // SAFETY: runs once, before this process's first model load; no simulation exists yet
        // (every one is made by `Simulation::load`, which waits for this `Once`).
        unsafe { set_log_handler(print_mujoco_message) }
    });
}

/// The handler [`route_mujoco_messages`] installs (must not panic: it runs behind FFI).
fn print_mujoco_message(message: &MjLogMessage) {
    let level = message.level();
    let serious = matches!(level, MjtLogLevel::mjLOG_WARNING | MjtLogLevel::mjLOG_ERROR);
    let subject = message.subject();
    if serious && !subject.contains("settotalmass") {
        tracing::warn!("MuJoCo {level:?}: {subject}");
    }
}
