//! `HalfCheetah-v5` (gymnasium 1.4 defaults): a planar cheetah paid for running forward,
//!
//! ```text
//! obs    = [qpos[1:], qvel]                                   (17)
//! reward = 1.0 · ẋ − 0.1 · Σ a²                               (never terminates)
//! reset  : qpos0 + U(−0.1, 0.1),  qvel = 0.1 · N(0, 1)
//! ```
//! with frame skip 5 (dt = 0.05) and the 1000-step time limit.
use super::locomotion::{Locomotion, ResetNoise};
use super::task::TaskSpec;

/// The `HalfCheetah-v5` task.
pub const HALF_CHEETAH: Locomotion = Locomotion {
    spec: TaskSpec {
        xml_file: "half_cheetah.xml",
        frame_skip: 5,
        max_episode_steps: 1000,
    },
    skipped_qpos: 1,
    velocity_clip: None,
    reset_noise: ResetNoise::NormalVelocity(0.1),
    forward_reward_weight: 1.0,
    ctrl_cost_weight: 0.1,
    health: None,
};
