//! `HalfCheetah-v5` (gymnasium 1.4 defaults): a planar cheetah paid for running forward,
//!
//! ```text
//! obs    = [qpos[1:], qvel]                                   (17)
//! reward = 1.0 · ẋ − 0.1 · Σ a²                               (never terminates)
//! reset  : qpos0 + U(−0.1, 0.1),  qvel = 0.1 · N(0, 1)
//! ```
//! with frame skip 5 (dt = 0.05) and the 1000-step time limit.
use rand_chacha::ChaCha8Rng;

use super::simulation::Simulation;
use super::task::{action_cost, forward_minus_ctrl, normal_velocity_reset, put_qpos_qvel};
use super::task::{Evaluation, Task, TaskSpec};

/// gymnasium's `reset_noise_scale`.
const RESET_NOISE_SCALE: f64 = 0.1;
/// gymnasium's `ctrl_cost_weight`, in the action's float32.
const CTRL_COST_WEIGHT: f32 = 0.1;

/// The `HalfCheetah-v5` task.
pub struct HalfCheetah;

impl Task for HalfCheetah {
    fn spec(&self) -> TaskSpec {
        TaskSpec {
            xml_file: "half_cheetah.xml",
            frame_skip: 5,
            max_episode_steps: 1000,
        }
    }

    fn obs_dim(&self, sim: &Simulation) -> usize {
        sim.nq() - 1 + sim.nv()
    }

    fn initial_state(&self, sim: &Simulation, rng: &mut ChaCha8Rng) -> (Vec<f64>, Vec<f64>) {
        normal_velocity_reset(sim, RESET_NOISE_SCALE, rng)
    }

    fn observe(&self, sim: &Simulation, obs: &mut [f32]) {
        put_qpos_qvel(sim, 1, None, obs);
    }

    fn evaluate(&self, _sim: &Simulation, action: &[f32], velocity: [f64; 2]) -> Evaluation {
        let ctrl_cost = action_cost(CTRL_COST_WEIGHT, action);
        let (reward, info) = forward_minus_ctrl(1.0, velocity[0], ctrl_cost, None);
        Evaluation {
            reward,
            terminated: false,
            info,
        }
    }
}
