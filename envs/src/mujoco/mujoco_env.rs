//! [`MujocoEnv`]: one gymnasium v5 MuJoCo env behind `gym.make` (its `TimeLimit` included) as
//! an [`Environment`].
//!
//! ```text
//! reset(seed): (qpos, qvel) ← task noise from the env's ChaCha8 RNG; sim.reset_to(qpos, qvel)
//! step(a):     p_before = p;  sim.step(a);  p = task.position;  v = (p − p_before) / dt
//!              (r, terminated) = task.evaluate(a, v);  truncated = steps ≥ max_episode_steps
//! ```
//! gymnasium draws its noise from numpy's PCG64, so only the distributions match; the parity
//! test injects gymnasium's post-reset state with [`MujocoEnv::reset_to_state`].
//!
//! Checkpoints: `mjData` is a C struct, so the env serialises what restores it exactly —
//! MuJoCo's full integration state (`mj_getState(mjSTATE_INTEGRATION)`: time, qpos, qvel,
//! act, warm start, ctrl, ...), the tracked position read at the last step (gymnasium reads
//! it from the previous step's `xpos`, which a fresh `mj_forward` would change), the time
//! limit counter and the RNG. The model is reloaded from the assets directory.
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::simulation::Simulation;
use super::task::{RewardInfo, Task};
use super::MujocoTask;
use crate::environment::{Action, Environment, StepOutcome};
use crate::error::EnvError;
use crate::exact_float;
use crate::render::Frame;
use crate::space::Space;

/// A gymnasium v5 MuJoCo env with its time limit.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(into = "Snapshot", try_from = "Snapshot")]
pub struct MujocoEnv {
    kind: MujocoTask,
    sim: Simulation,
    obs_dim: usize,
    elapsed_steps: u32,
    needs_reset: bool,
    /// The task's tracked position after the last reset or step.
    position: [f64; 2],
    last_info: RewardInfo,
    rng: ChaCha8Rng,
    /// gymnasium's renderer of this env's pictures, made at the first `render` (builds with
    /// the gymnasium bridge only).
    #[cfg(feature = "gym")]
    painter: Option<std::sync::Arc<crate::gym::mujoco_painter::MujocoPainter>>,
}

impl MujocoEnv {
    /// Loads the task's model (assets dir from `SOAP_MUJOCO_ASSETS`); the RNG starts as if
    /// seeded with 0. Must be reset before stepping.
    pub fn new(kind: MujocoTask) -> Result<Self, EnvError> {
        let sim = Simulation::load(kind.task().spec().xml_file)?;
        kind.task()
            .check(&sim)
            .map_err(|reason| EnvError::InvalidParameter { reason })?;
        let obs_dim = kind.task().obs_dim(&sim);
        let position = kind.task().position(&sim);
        Ok(Self {
            kind,
            sim,
            obs_dim,
            elapsed_steps: 0,
            needs_reset: true,
            position,
            last_info: RewardInfo::default(),
            rng: ChaCha8Rng::seed_from_u64(0),
            #[cfg(feature = "gym")]
            painter: None,
        })
    }

    /// Which task this is.
    pub fn kind(&self) -> MujocoTask {
        self.kind
    }

    fn task(&self) -> &'static dyn Task {
        self.kind.task()
    }

    /// The simulation, for inspection (qpos, qvel, contact forces).
    pub fn simulation(&self) -> &Simulation {
        &self.sim
    }

    /// gymnasium's reward `info` of the last step.
    pub fn last_info(&self) -> &RewardInfo {
        &self.last_info
    }

    /// Steps taken in the current episode.
    pub fn elapsed_steps(&self) -> u32 {
        self.elapsed_steps
    }

    /// Starts an episode from a given post-reset state (gymnasium's `reset` with its noise
    /// replaced by `qpos`, `qvel`) and writes the first observation.
    pub fn reset_to_state(&mut self, qpos: &[f64], qvel: &[f64], obs: &mut [f32]) -> Result<(), EnvError> {
        for (what, got, expected) in [
            ("qpos", qpos.len(), self.sim.nq()),
            ("qvel", qvel.len(), self.sim.nv()),
            ("observation", obs.len(), self.obs_dim),
        ] {
            if got != expected {
                return Err(EnvError::BufferLength { what, expected, got });
            }
        }
        self.sim.reset_to(qpos, qvel);
        self.position = self.task().position(&self.sim);
        self.elapsed_steps = 0;
        self.needs_reset = false;
        self.last_info = RewardInfo::default();
        self.task().observe(&self.sim, obs);
        Ok(())
    }
}

impl Environment for MujocoEnv {
    fn observation_space(&self) -> Space {
        Space::Box {
            low: vec![f32::NEG_INFINITY; self.obs_dim],
            high: vec![f32::INFINITY; self.obs_dim],
        }
    }

    fn action_space(&self) -> Space {
        let (low, high) = self.sim.ctrl_range();
        Space::Box { low, high }
    }

    /// gymnasium's picture of the current state; none in a build without the gymnasium bridge.
    fn render(&mut self) -> Result<Option<Frame>, EnvError> {
        #[cfg(feature = "gym")]
        {
            let painter = match &self.painter {
                Some(p) => p.clone(),
                None => {
                    let p = std::sync::Arc::new(crate::gym::mujoco_painter::MujocoPainter::new(self.kind.id())?);
                    self.painter.insert(p).clone()
                }
            };
            let data = self.sim.data();
            painter.paint(data.qpos(), data.qvel()).map(Some)
        }
        #[cfg(not(feature = "gym"))]
        Ok(None)
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) {
        if let Some(seed) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        let (qpos, qvel) = self.task().initial_state(&self.sim, &mut self.rng);
        assert_eq!(obs.len(), self.obs_dim, "observation buffer sized from the space");
        // Lengths come from the model itself, so this cannot fail.
        let _ = self.reset_to_state(&qpos, &qvel, obs);
    }

    fn step(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        if self.needs_reset {
            return Err(EnvError::NeedsReset);
        }
        if obs.len() != self.obs_dim {
            return Err(EnvError::BufferLength {
                what: "observation",
                expected: self.obs_dim,
                got: obs.len(),
            });
        }
        let a = match action {
            Action::Continuous(a) if a.len() == self.sim.nu() && a.iter().all(|v| v.is_finite()) => a,
            other => {
                return Err(EnvError::InvalidAction {
                    action: format!("{other:?}"),
                    space: self.action_space(),
                })
            }
        };
        let spec = self.task().spec();
        let before = self.position;
        self.sim.step(a, spec.frame_skip);
        let after = self.task().position(&self.sim);
        let dt = self.sim.dt(spec.frame_skip);
        let velocity = [(after[0] - before[0]) / dt, (after[1] - before[1]) / dt];
        let evaluation = self.task().evaluate(&self.sim, a, velocity);
        self.task().observe(&self.sim, obs);
        self.position = after;
        self.last_info = evaluation.info;
        self.elapsed_steps = self.elapsed_steps.saturating_add(1);
        let truncated = self.elapsed_steps >= spec.max_episode_steps;
        self.needs_reset = evaluation.terminated || truncated;
        Ok(StepOutcome {
            reward: evaluation.reward,
            terminated: evaluation.terminated,
            truncated,
            game: None,
        })
    }
}

/// What a checkpoint holds of a [`MujocoEnv`] (see the module docs).
#[derive(Serialize, Deserialize)]
struct Snapshot {
    kind: MujocoTask,
    #[serde(with = "exact_float::f64_vec")]
    integration_state: Vec<f64>,
    #[serde(with = "exact_float::f64_array")]
    position: [f64; 2],
    elapsed_steps: u32,
    needs_reset: bool,
    last_info: RewardInfo,
    rng: ChaCha8Rng,
}

impl From<MujocoEnv> for Snapshot {
    fn from(env: MujocoEnv) -> Self {
        Self {
            kind: env.kind,
            integration_state: env.sim.integration_state(),
            position: env.position,
            elapsed_steps: env.elapsed_steps,
            needs_reset: env.needs_reset,
            last_info: env.last_info,
            rng: env.rng,
        }
    }
}

impl TryFrom<Snapshot> for MujocoEnv {
    type Error = EnvError;

    fn try_from(snapshot: Snapshot) -> Result<Self, EnvError> {
        let mut env = MujocoEnv::new(snapshot.kind)?;
        env.sim.set_integration_state(&snapshot.integration_state)?;
        env.position = snapshot.position;
        env.elapsed_steps = snapshot.elapsed_steps;
        env.needs_reset = snapshot.needs_reset;
        env.last_info = snapshot.last_info;
        env.rng = snapshot.rng;
        Ok(env)
    }
}
