//! `Swimmer-v5` (gymnasium 1.4 defaults): a three-link swimmer in a viscous fluid,
//!
//! ```text
//! obs    = [qpos[2:], qvel]                                   (8)
//! reward = 1.0 · ẋ − 1e−4 · Σ a²                              (never terminates)
//! reset  : qpos0 + U(−0.1, 0.1),  qvel = U(−0.1, 0.1)
//! ```
//! with frame skip 4 (dt = 0.04) and the 1000-step time limit; ẋ from the root's (x, y).
use rand_chacha::ChaCha8Rng;

use super::simulation::Simulation;
use super::task::{action_cost, forward_minus_ctrl, put_qpos_qvel, uniform_reset};
use super::task::{Evaluation, Task, TaskSpec};

/// gymnasium's `reset_noise_scale`.
const RESET_NOISE_SCALE: f64 = 0.1;
/// gymnasium's `ctrl_cost_weight`, in the action's float32.
const CTRL_COST_WEIGHT: f32 = 1e-4;

/// The `Swimmer-v5` task.
pub struct Swimmer;

impl Task for Swimmer {
    fn spec(&self) -> TaskSpec {
        TaskSpec {
            xml_file: "swimmer.xml",
            frame_skip: 4,
            max_episode_steps: 1000,
        }
    }

    fn obs_dim(&self, sim: &Simulation) -> usize {
        sim.nq() - 2 + sim.nv()
    }

    fn initial_state(&self, sim: &Simulation, rng: &mut ChaCha8Rng) -> (Vec<f64>, Vec<f64>) {
        uniform_reset(sim, RESET_NOISE_SCALE, rng)
    }

    fn position(&self, sim: &Simulation) -> [f64; 2] {
        let qpos = sim.data().qpos();
        [qpos[0], qpos[1]]
    }

    fn observe(&self, sim: &Simulation, obs: &mut [f32]) {
        put_qpos_qvel(sim, 2, None, obs);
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
