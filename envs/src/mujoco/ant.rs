//! `Ant-v5` (gymnasium 1.4 defaults): a four-legged walker in 3D,
//!
//! ```text
//! obs     = [qpos[2:], qvel, clip(cfrc_ext, −1, 1)[1:]]               (105)
//! healthy = all(isfinite([qpos, qvel])) ∧ 0.2 ≤ z ≤ 1.0
//! reward  = (ẋ + 1.0 · healthy) − (0.5 · Σ a² + 5e−4 · Σ clip(cfrc_ext, −1, 1)²)
//! reset   : qpos0 + U(−0.1, 0.1),  qvel = 0.1 · N(0, 1);   terminated = ¬healthy
//! ```
//! with frame skip 5 (dt = 0.05), the 1000-step time limit and ẋ from the torso's (body 1)
//! `xpos`. The contact-force sum runs over all `nbody × 6` entries in numpy's pairwise order.
use rand_chacha::ChaCha8Rng;

use super::numpy_sum::numpy_sum;
use super::simulation::Simulation;
use super::task::{action_cost, normal_velocity_reset, put, put_qpos_qvel};
use super::task::{Evaluation, RewardInfo, Task, TaskSpec};

/// gymnasium's `reset_noise_scale`.
const RESET_NOISE_SCALE: f64 = 0.1;
/// gymnasium's `ctrl_cost_weight`, in the action's float32.
const CTRL_COST_WEIGHT: f32 = 0.5;
/// gymnasium's `contact_cost_weight`.
const CONTACT_COST_WEIGHT: f64 = 5e-4;
/// gymnasium's `contact_force_range`.
const CONTACT_FORCE_RANGE: (f64, f64) = (-1.0, 1.0);
/// gymnasium's `healthy_reward`.
const HEALTHY_REWARD: f64 = 1.0;
/// `healthy_z_range` (closed interval).
const HEALTHY_Z: (f64, f64) = (0.2, 1.0);
/// `main_body`: the torso, whose `xpos` tracks progress.
const MAIN_BODY: usize = 1;

/// The `Ant-v5` task.
pub struct Ant;

/// `np.clip(cfrc_ext, −1, 1)`, flattened body by body.
fn contact_forces(sim: &Simulation) -> impl Iterator<Item = f64> + '_ {
    let (lo, hi) = CONTACT_FORCE_RANGE;
    sim.data().cfrc_ext().iter().flatten().map(move |&f| f.clamp(lo, hi))
}

impl Task for Ant {
    fn spec(&self) -> TaskSpec {
        TaskSpec {
            xml_file: "ant.xml",
            frame_skip: 5,
            max_episode_steps: 1000,
        }
    }

    fn obs_dim(&self, sim: &Simulation) -> usize {
        sim.nq() - 2 + sim.nv() + 6 * (sim.data().cfrc_ext().len() - 1)
    }

    fn initial_state(&self, sim: &Simulation, rng: &mut ChaCha8Rng) -> (Vec<f64>, Vec<f64>) {
        normal_velocity_reset(sim, RESET_NOISE_SCALE, rng)
    }

    fn position(&self, sim: &Simulation) -> [f64; 2] {
        let xpos = sim.data().xpos()[MAIN_BODY];
        [xpos[0], xpos[1]]
    }

    fn observe(&self, sim: &Simulation, obs: &mut [f32]) {
        let end = put_qpos_qvel(sim, 2, None, obs);
        put(obs, end, contact_forces(sim).skip(6));
    }

    fn evaluate(&self, sim: &Simulation, action: &[f32], velocity: [f64; 2]) -> Evaluation {
        let (qpos, qvel) = (sim.data().qpos(), sim.data().qvel());
        let (lo, hi) = HEALTHY_Z;
        let finite = qpos.iter().chain(qvel).all(|v| v.is_finite());
        let healthy = finite && lo <= qpos[2] && qpos[2] <= hi;
        let reward_survive = if healthy { HEALTHY_REWARD } else { 0.0 };
        let x_velocity = velocity[0];
        let ctrl_cost = action_cost(CTRL_COST_WEIGHT, action);
        let squares: Vec<f64> = contact_forces(sim).map(|f| f * f).collect();
        let contact_cost = CONTACT_COST_WEIGHT * numpy_sum(&squares);
        let reward = (x_velocity + reward_survive) - (ctrl_cost + contact_cost);
        let info = RewardInfo {
            x_velocity,
            reward_forward: x_velocity,
            reward_ctrl: -ctrl_cost,
            reward_contact: -contact_cost,
            reward_survive,
            ..RewardInfo::default()
        };
        Evaluation {
            reward,
            terminated: !healthy,
            info,
        }
    }
}
