//! gymnasium v5 MuJoCo environments over mujoco-rs (ARCHITECTURE.md, "Environments"), bit for bit with gymnasium
//! 1.4 on MuJoCo 3.17 given the same initial state and actions.
//!
//! The ids ([`MujocoTask`]) are always known, so a build without the `mujoco` feature can say
//! what is missing; the simulation itself needs the feature and `make mujoco-setup`.
//!
//! # Layout
//! - [`simulation`]: gymnasium's `MujocoEnv` base (load, reset, frame-skipped step, state).
//! - [`task`]: the per-env trait, reward components ([`RewardInfo`]), shared reward helpers.
//! - [`mujoco_env`]: [`MujocoEnv`], the `Environment` (time limit, RNG, checkpoint serde).
//! - [`numpy_sum`]: numpy's pairwise `np.sum`, the order gymnasium's costs are summed in.
//! - [`locomotion`]: the planar envs' shared task, parameterised by constants.
//! - one file per env: [`half_cheetah`], [`hopper`], [`walker2d`], [`ant`], [`humanoid`],
//!   [`swimmer`], [`reacher`].
use serde::{Deserialize, Serialize};

#[cfg(feature = "mujoco")]
pub mod ant;
#[cfg(feature = "mujoco")]
pub mod half_cheetah;
#[cfg(feature = "mujoco")]
pub mod hopper;
#[cfg(feature = "mujoco")]
pub mod humanoid;
#[cfg(feature = "mujoco")]
pub mod locomotion;
#[cfg(feature = "mujoco")]
pub mod mujoco_env;
pub mod numpy_sum;
#[cfg(feature = "mujoco")]
pub mod reacher;
#[cfg(feature = "mujoco")]
pub mod simulation;
#[cfg(feature = "mujoco")]
pub mod swimmer;
#[cfg(feature = "mujoco")]
pub mod task;
#[cfg(feature = "mujoco")]
pub mod walker2d;

#[cfg(feature = "mujoco")]
pub use mujoco_env::MujocoEnv;
#[cfg(feature = "mujoco")]
pub use task::RewardInfo;

/// The gymnasium v5 MuJoCo envs this crate implements, by id.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum MujocoTask {
    /// `HalfCheetah-v5`.
    HalfCheetah,
    /// `Hopper-v5`.
    Hopper,
    /// `Walker2d-v5`.
    Walker2d,
    /// `Ant-v5`.
    Ant,
    /// `Humanoid-v5`.
    Humanoid,
    /// `Swimmer-v5`.
    Swimmer,
    /// `Reacher-v5`.
    Reacher,
}

impl MujocoTask {
    /// Every task, in the order the paper's tables list them (then Reacher).
    pub const ALL: [MujocoTask; 7] = [
        MujocoTask::HalfCheetah,
        MujocoTask::Hopper,
        MujocoTask::Walker2d,
        MujocoTask::Ant,
        MujocoTask::Humanoid,
        MujocoTask::Swimmer,
        MujocoTask::Reacher,
    ];

    /// The gymnasium id.
    pub fn id(self) -> &'static str {
        match self {
            MujocoTask::HalfCheetah => "HalfCheetah-v5",
            MujocoTask::Hopper => "Hopper-v5",
            MujocoTask::Walker2d => "Walker2d-v5",
            MujocoTask::Ant => "Ant-v5",
            MujocoTask::Humanoid => "Humanoid-v5",
            MujocoTask::Swimmer => "Swimmer-v5",
            MujocoTask::Reacher => "Reacher-v5",
        }
    }

    /// The task with this gymnasium id, if any.
    pub fn from_id(id: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.id() == id)
    }

    /// The implementation of this task.
    #[cfg(feature = "mujoco")]
    pub fn task(self) -> &'static dyn task::Task {
        match self {
            MujocoTask::HalfCheetah => &half_cheetah::HALF_CHEETAH,
            MujocoTask::Hopper => &hopper::HOPPER,
            MujocoTask::Walker2d => &walker2d::WALKER2D,
            MujocoTask::Ant => &ant::Ant,
            MujocoTask::Humanoid => &humanoid::Humanoid,
            MujocoTask::Swimmer => &swimmer::SWIMMER,
            MujocoTask::Reacher => &reacher::Reacher,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_round_trip() {
        for task in MujocoTask::ALL {
            assert_eq!(MujocoTask::from_id(task.id()), Some(task));
        }
        assert_eq!(MujocoTask::from_id("HalfCheetah-v4"), None);
    }
}
