//! `Walker2d-v5` (gymnasium 1.4 defaults, `walker2d_v5.xml`): a planar biped,
//!
//! ```text
//! obs     = [qpos[1:], clip(qvel, −10, 10)]                          (17)
//! healthy = 0.8 < z < 2.0 ∧ −1 < θ < 1,  (z, θ) = qpos[1:3]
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
/// `healthy_z_range` (open interval).
const HEALTHY_Z: (f64, f64) = (0.8, 2.0);
/// `healthy_angle_range` (open interval).
const HEALTHY_ANGLE: (f64, f64) = (-1.0, 1.0);

/// The `Walker2d-v5` task.
pub struct Walker2d;

impl Task for Walker2d {
    fn spec(&self) -> TaskSpec {
        TaskSpec {
            xml_file: "walker2d_v5.xml",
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
        let qpos = sim.data().qpos();
        let healthy = open_interval(HEALTHY_Z, qpos[1]) && open_interval(HEALTHY_ANGLE, qpos[2]);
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
