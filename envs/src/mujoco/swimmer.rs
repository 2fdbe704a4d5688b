//! `Swimmer-v5` (gymnasium 1.4 defaults): a three-link swimmer in a viscous fluid,
//!
//! ```text
//! obs    = [qpos[2:], qvel]                                   (8)
//! reward = 1.0 · ẋ − 1e−4 · Σ a²                              (never terminates)
//! reset  : qpos0 + U(−0.1, 0.1),  qvel = U(−0.1, 0.1)
//! ```
//! with frame skip 4 (dt = 0.04) and the 1000-step time limit; ẋ from the root's x.
use super::locomotion::{Locomotion, ResetNoise};
use super::task::TaskSpec;

/// The `Swimmer-v5` task.
pub const SWIMMER: Locomotion = Locomotion {
    spec: TaskSpec {
        xml_file: "swimmer.xml",
        frame_skip: 4,
        max_episode_steps: 1000,
    },
    skipped_qpos: 2,
    velocity_clip: None,
    reset_noise: ResetNoise::Uniform(0.1),
    forward_reward_weight: 1.0,
    ctrl_cost_weight: 1e-4,
    health: None,
};
