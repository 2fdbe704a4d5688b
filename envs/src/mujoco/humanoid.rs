//! `Humanoid-v5` (gymnasium 1.4 defaults): a 3D humanoid paid for walking forward,
//!
//! ```text
//! obs     = [qpos[2:], qvel, cinert[1:], cvel[1:], qfrc_actuator[6:], cfrc_ext[1:]]   (348)
//! healthy = 1.0 < z < 2.0
//! reward  = (1.25 · ẋ + 5.0 · healthy) − (0.1 · Σ ctrl² + min(5e−7 · Σ cfrc_ext², 10))
//! reset   : qpos0 + U(−0.01, 0.01),  qvel = U(−0.01, 0.01);   terminated = ¬healthy
//! ```
//! with frame skip 5 (dt = 0.015), the 1000-step time limit and ẋ from the centre of mass
//! `Σ_b m_b · xipos_b / Σ_b m_b`. The ctrl cost reads `data.ctrl` (float64), not the action.
use rand_chacha::ChaCha8Rng;

use super::numpy_sum::{numpy_sum, numpy_sum_of_squares};
use super::simulation::Simulation;
use super::task::{open_interval, put, put_qpos_qvel, uniform_reset};
use super::task::{Evaluation, RewardInfo, Task, TaskSpec};

/// gymnasium's `reset_noise_scale`.
const RESET_NOISE_SCALE: f64 = 1e-2;
/// gymnasium's `forward_reward_weight`.
const FORWARD_REWARD_WEIGHT: f64 = 1.25;
/// gymnasium's `ctrl_cost_weight` (applied to the float64 `data.ctrl`).
const CTRL_COST_WEIGHT: f64 = 0.1;
/// gymnasium's `contact_cost_weight`.
const CONTACT_COST_WEIGHT: f64 = 5e-7;
/// Upper end of `contact_cost_range` (the lower end is −∞).
const CONTACT_COST_MAX: f64 = 10.0;
/// gymnasium's `healthy_reward`.
const HEALTHY_REWARD: f64 = 5.0;
/// `healthy_z_range` (open interval).
const HEALTHY_Z: (f64, f64) = (1.0, 2.0);

/// The `Humanoid-v5` task.
pub struct Humanoid;

impl Task for Humanoid {
    fn spec(&self) -> TaskSpec {
        TaskSpec {
            xml_file: "humanoid.xml",
            frame_skip: 5,
            max_episode_steps: 1000,
        }
    }

    fn obs_dim(&self, sim: &Simulation) -> usize {
        let bodies = sim.data().cfrc_ext().len() - 1;
        sim.nq() - 2 + sim.nv() + bodies * (10 + 6 + 6) + (sim.nv() - 6)
    }

    fn initial_state(&self, sim: &Simulation, rng: &mut ChaCha8Rng) -> (Vec<f64>, Vec<f64>) {
        uniform_reset(sim, RESET_NOISE_SCALE, rng)
    }

    /// gymnasium's `mass_center`: `einsum('b,bj->j', body_mass, xipos)` (a left-to-right sum
    /// over bodies) over `body_mass.sum()` (pairwise).
    fn position(&self, sim: &Simulation) -> [f64; 2] {
        let mass = sim.model().body_mass();
        let mut num = [0.0f64; 2];
        for (m, xipos) in mass.iter().zip(sim.data().xipos()) {
            num[0] += m * xipos[0];
            num[1] += m * xipos[1];
        }
        let denom = numpy_sum(mass);
        [num[0] / denom, num[1] / denom]
    }

    fn observe(&self, sim: &Simulation, obs: &mut [f32]) {
        let data = sim.data();
        let mut end = put_qpos_qvel(sim, 2, None, obs);
        end = put(obs, end, data.cinert()[1..].iter().flatten().copied());
        end = put(obs, end, data.cvel()[1..].iter().flatten().copied());
        end = put(obs, end, data.qfrc_actuator()[6..].iter().copied());
        put(obs, end, data.cfrc_ext()[1..].iter().flatten().copied());
    }

    fn evaluate(&self, sim: &Simulation, _action: &[f32], velocity: [f64; 2]) -> Evaluation {
        let data = sim.data();
        let healthy = open_interval(HEALTHY_Z, data.qpos()[2]);
        let reward_survive = if healthy { HEALTHY_REWARD } else { 0.0 };
        let reward_forward = FORWARD_REWARD_WEIGHT * velocity[0];
        let ctrl_cost = CTRL_COST_WEIGHT * numpy_sum_of_squares(data.ctrl());
        let forces: Vec<f64> = data.cfrc_ext().iter().flatten().copied().collect();
        let raw_contact = CONTACT_COST_WEIGHT * numpy_sum_of_squares(&forces);
        // np.clip keeps NaN (f64::min would not).
        let contact_cost = if raw_contact > CONTACT_COST_MAX {
            CONTACT_COST_MAX
        } else {
            raw_contact
        };
        let reward = (reward_forward + reward_survive) - (ctrl_cost + contact_cost);
        let info = RewardInfo {
            x_velocity: velocity[0],
            reward_forward,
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
