//! The planar locomotion envs (HalfCheetah, Hopper, Walker2d, Swimmer) as one parameterised
//! [`Task`]: they differ only in constants and in their health rule.
//!
//! ```text
//! obs    = [qpos[skip:], clip(qvel, −c, c)]                 (no clip for HalfCheetah, Swimmer)
//! reward = w_f · ẋ − w_c · Σ a²                             (no healthy term)
//!        = (w_f · ẋ + r_h · healthy) − w_c · Σ a²;   terminated = ¬healthy
//! ```
//! with ẋ from the root's qpos[0] and the costs in float32 as numpy computes them.
use rand_chacha::ChaCha8Rng;

use super::simulation::Simulation;
use super::task::{action_cost, forward_minus_ctrl, normal_velocity_reset, put_qpos_qvel, uniform_reset};
use super::task::{Evaluation, Task, TaskSpec};

/// gymnasium's reset noise for these envs.
#[derive(Clone, Copy, Debug)]
pub enum ResetNoise {
    /// `qpos0 + U(−s, s)`, `qvel = U(−s, s)`.
    Uniform(f64),
    /// `qpos0 + U(−s, s)`, `qvel = s · N(0, 1)`.
    NormalVelocity(f64),
}

/// `terminate_when_unhealthy` with its `healthy_reward` and `is_healthy` rule.
#[derive(Clone, Copy, Debug)]
pub struct Health {
    /// Reward per healthy step.
    pub reward: f64,
    /// gymnasium's `is_healthy` on the post-step state.
    pub is_healthy: fn(&Simulation) -> bool,
}

/// One planar locomotion env's constants (gymnasium's constructor defaults).
#[derive(Clone, Copy, Debug)]
pub struct Locomotion {
    /// File, frame skip, time limit.
    pub spec: TaskSpec,
    /// Leading qpos entries left out of the observation
    /// (`exclude_current_positions_from_observation`).
    pub skipped_qpos: usize,
    /// Symmetric clip of qvel in the observation, if any.
    pub velocity_clip: Option<f64>,
    /// `reset_model`'s noise.
    pub reset_noise: ResetNoise,
    /// `forward_reward_weight`.
    pub forward_reward_weight: f64,
    /// `ctrl_cost_weight`, in the action's float32.
    pub ctrl_cost_weight: f32,
    /// The health rule, for the envs that terminate.
    pub health: Option<Health>,
}

impl Task for Locomotion {
    fn spec(&self) -> TaskSpec {
        self.spec
    }

    fn obs_dim(&self, sim: &Simulation) -> usize {
        sim.nq() - self.skipped_qpos + sim.nv()
    }

    fn initial_state(&self, sim: &Simulation, rng: &mut ChaCha8Rng) -> (Vec<f64>, Vec<f64>) {
        match self.reset_noise {
            ResetNoise::Uniform(scale) => uniform_reset(sim, scale, rng),
            ResetNoise::NormalVelocity(scale) => normal_velocity_reset(sim, scale, rng),
        }
    }

    fn observe(&self, sim: &Simulation, obs: &mut [f32]) {
        put_qpos_qvel(sim, self.skipped_qpos, self.velocity_clip, obs);
    }

    fn evaluate(&self, sim: &Simulation, action: &[f32], velocity: [f64; 2]) -> Evaluation {
        let ctrl_cost = action_cost(self.ctrl_cost_weight, action);
        let healthy = self.health.map(|h| (h.is_healthy)(sim));
        let healthy_reward = self.health.zip(healthy).map(|(h, ok)| if ok { h.reward } else { 0.0 });
        let (reward, info) = forward_minus_ctrl(self.forward_reward_weight, velocity[0], ctrl_cost, healthy_reward);
        Evaluation {
            reward,
            terminated: healthy == Some(false),
            info,
        }
    }
}

/// Hopper's and Walker2d's shared constants: frame skip 4, qvel clipped to ±10 in the
/// observation, U(±0.005) reset noise, weights 1.0 (forward), 1e−3 (ctrl), 1.0 (healthy).
pub const fn hopping(xml_file: &'static str, is_healthy: fn(&Simulation) -> bool) -> Locomotion {
    Locomotion {
        spec: TaskSpec {
            xml_file,
            frame_skip: 4,
            max_episode_steps: 1000,
        },
        skipped_qpos: 1,
        velocity_clip: Some(10.0),
        reset_noise: ResetNoise::Uniform(5e-3),
        forward_reward_weight: 1.0,
        ctrl_cost_weight: 1e-3,
        health: Some(Health {
            reward: 1.0,
            is_healthy,
        }),
    }
}
