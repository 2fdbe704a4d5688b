//! `Hopper-v5` (gymnasium 1.4 defaults): a one-legged planar hopper,
//!
//! ```text
//! obs     = [qpos[1:], clip(qvel, −10, 10)]                          (11)
//! healthy = all(−100 < [qpos, qvel][2:] < 100) ∧ 0.7 < z < ∞ ∧ −0.2 < θ < 0.2,  (z, θ) = qpos[1:3]
//! reward  = (1.0 · ẋ + 1.0 · healthy) − 1e−3 · Σ a²;   terminated = ¬healthy
//! reset   : qpos0 + U(−0.005, 0.005),  qvel = U(−0.005, 0.005)
//! ```
//! with frame skip 4 (dt = 0.008) and the 1000-step time limit.
use rand_chacha::ChaCha8Rng;

use super::simulation::Simulation;
use super::task::{action_cost, forward_minus_ctrl, open_interval, put_qpos_qvel, uniform_reset};
use super::task::{Evaluation, Task, TaskSpec};

/// gymnasium's `reset_noise_scale`.
const RESET_NOISE_SCALE: f64 = 5e-3;
/// gymnasium's `ctrl_cost_weight`, in the action's float32.
const CTRL_COST_WEIGHT: f32 = 1e-3;
/// gymnasium's `healthy_reward`.
const HEALTHY_REWARD: f64 = 1.0;
/// `healthy_state_range` (open interval) for every state entry but root x and z.
const HEALTHY_STATE: (f64, f64) = (-100.0, 100.0);
/// `healthy_z_range` (open interval).
const HEALTHY_Z: (f64, f64) = (0.7, f64::INFINITY);
/// `healthy_angle_range` (open interval).
const HEALTHY_ANGLE: (f64, f64) = (-0.2, 0.2);

/// The `Hopper-v5` task.
pub struct Hopper;

impl Hopper {
    /// gymnasium's `is_healthy`.
    fn is_healthy(sim: &Simulation) -> bool {
        let (qpos, qvel) = (sim.data().qpos(), sim.data().qvel());
        let state_ok = qpos[2..]
            .iter()
            .chain(qvel)
            .all(|&s| open_interval(HEALTHY_STATE, s));
        state_ok && open_interval(HEALTHY_Z, qpos[1]) && open_interval(HEALTHY_ANGLE, qpos[2])
    }
}

impl Task for Hopper {
    fn spec(&self) -> TaskSpec {
        TaskSpec {
            xml_file: "hopper.xml",
            frame_skip: 4,
            max_episode_steps: 1000,
        }
    }

    fn obs_dim(&self, sim: &Simulation) -> usize {
        sim.nq() - 1 + sim.nv()
    }

    fn initial_state(&self, sim: &Simulation, rng: &mut ChaCha8Rng) -> (Vec<f64>, Vec<f64>) {
        uniform_reset(sim, RESET_NOISE_SCALE, rng)
    }

    fn observe(&self, sim: &Simulation, obs: &mut [f32]) {
        put_qpos_qvel(sim, 1, Some(10.0), obs);
    }

    fn evaluate(&self, sim: &Simulation, action: &[f32], velocity: [f64; 2]) -> Evaluation {
        let healthy = Self::is_healthy(sim);
        let healthy_reward = if healthy { HEALTHY_REWARD } else { 0.0 };
        let ctrl_cost = action_cost(CTRL_COST_WEIGHT, action);
        let (reward, info) = forward_minus_ctrl(1.0, velocity[0], ctrl_cost, Some(healthy_reward));
        Evaluation {
            reward,
            terminated: !healthy,
            info,
        }
    }
}
